// The progress bar; see progress.h.
#include "autograd/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace pnp {

namespace {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const long s = long(seconds + 0.5);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", s / 3600, (s / 60) % 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%02ld:%02ld", s / 60, s % 60);
  return buf;
}

}  // namespace

ProgressBar::ProgressBar(std::string label, int64_t total, std::string unit, bool quiet)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total), quiet_(quiet), tty_(isatty(STDERR_FILENO) != 0) {
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

ProgressBar::~ProgressBar() { finish(); }

void ProgressBar::tick(int64_t n, const std::string& status) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += n;
  if (!status.empty()) status_ = status;
  draw(false);
}

void ProgressBar::resume_at(int64_t done) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ = resumed_ = done;
  draw(false);
}

void ProgressBar::set_status(const std::string& status) {
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = status;
}

void ProgressBar::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  draw(true);
}

void ProgressBar::draw(bool final) {
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double fraction = total_ > 0 ? double(done_) / double(total_) : 1.0;
  if (final && !tty_ && last_logged_fraction_ == fraction) return;  // the last tick already logged this line
  if (!final) {
    if (tty_ && std::chrono::duration<double>(now - last_draw_).count() < 0.2) return;
    // Without a terminal: a line at every 10%.
    if (!tty_ && std::floor(fraction * 10) <= std::floor(last_logged_fraction_ * 10)) return;
  }
  last_draw_ = now;
  last_logged_fraction_ = fraction;
  const double rate = elapsed > 0 ? double(done_ - resumed_) / elapsed : 0;
  const double eta = rate > 0 ? double(total_ - done_) / rate : NAN;
  constexpr int kWidth = 28;
  const int filled = int(std::lround(std::min(1.0, fraction) * kWidth));
  std::string bar(size_t(filled), '#');
  bar.append(size_t(kWidth - filled), '.');
  std::fprintf(stderr, "%s%s [%s] %lld/%lld %s  %.1f %s/s  %s elapsed  ETA %s%s%s%s", tty_ ? "\r\033[K" : "", label_.c_str(), bar.c_str(),
               (long long)done_, (long long)total_, unit_.c_str(), rate, unit_.c_str(), format_duration(elapsed).c_str(),
               format_duration(final ? 0 : eta).c_str(), status_.empty() ? "" : "  ", status_.c_str(), (final || !tty_) ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace pnp
