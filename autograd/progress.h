// A terminal progress bar for long work (dataset generation, training, evaluation): done/total,
// rate, elapsed and ETA, redrawn at most a few times a second on stderr, and one plain line per
// update when stderr is not a terminal (CI logs). Thread-safe: tick() may be called from OpenMP
// workers.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace pnp {

class ProgressBar {
 public:
  // `unit` names what is counted ("sweeps", "steps"); quiet = draw nothing.
  ProgressBar(std::string label, int64_t total, std::string unit, bool quiet = false);
  ~ProgressBar();
  void tick(int64_t n = 1, const std::string& status = "");
  // Work done before this bar started (a resumed run): counted as done, left out of the rate and ETA.
  void resume_at(int64_t done);
  void set_status(const std::string& status);
  void finish();  // draws the final state and a newline (also done by the destructor)
  int64_t done() const { return done_; }

 private:
  void draw(bool final);

  std::string label_, unit_, status_;
  int64_t total_ = 0, done_ = 0, resumed_ = 0;
  bool quiet_ = false, finished_ = false, tty_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
  double last_logged_fraction_ = -1;
  std::mutex mutex_;
};

}  // namespace pnp
