// The tape: every differentiable op appends one Node (its backward closure) in execution
// order, and backward is a plain reverse loop over the nodes. See Note [Tape lifetime] in
// docs/architecture.md.
//
// Each thread has a current tape. It spans every op recorded since the last backward, so one
// tape naturally covers a whole clip of frames. backward() consumes the tape: it runs the
// nodes, releases every closure (and with it every saved tensor) and, if the tape was the
// thread's current one, installs a fresh current tape. TapeScope gives a block its own tape.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

namespace pnp {

// Grad mode: ops record onto the tape only when it is on (the default) and some input needs
// a gradient. Thread-local.
class GradMode {
 public:
  static bool enabled();
  static void set_enabled(bool enabled);
};

// RAII: grad mode off for a scope (inference, optimizer updates, matching).
class NoGradGuard {
 public:
  NoGradGuard() : previous_(GradMode::enabled()) { GradMode::set_enabled(false); }
  ~NoGradGuard() { GradMode::set_enabled(previous_); }
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool previous_;
};

class Tape;

// What a recorded value remembers of its tape. It outlives the tape itself, so a value can
// tell "its tape ran backward" from "its tape was destroyed without backward".
struct TapeState {
  uint64_t id = 0;
  Tape* tape = nullptr;   // null once the tape is destroyed
  bool released = false;  // set by backward (or release())
};

class Tape : public std::enable_shared_from_this<Tape> {
 public:
  struct Node {
    const char* op;                  // the op's name, for error messages
    std::function<void()> backward;  // reads the output gradient, accumulates into the inputs
  };

  // The calling thread's current tape (created on first use).
  static std::shared_ptr<Tape> current();

  int64_t size() const { return int64_t(nodes_.size()); }
  bool released() const { return state_->released; }
  uint64_t id() const { return state_->id; }
  const std::shared_ptr<TapeState>& state() const { return state_; }

  int64_t push(const char* op, std::function<void()> backward);
  // Runs nodes[from], nodes[from-1], ..., nodes[0], releasing each closure after it runs,
  // then releases the tape. Called by Var::backward.
  void run_backward(int64_t from);
  // Drops every node without running it (e.g. a forward pass whose loss is not needed).
  void release();

  Tape();
  ~Tape();
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

 private:
  std::vector<Node> nodes_;
  std::shared_ptr<TapeState> state_;
};

// RAII: a fresh tape is current for the scope; the previous one is restored on exit. Vars
// recorded on the scope's tape can no longer be differentiated once the scope ends.
class TapeScope {
 public:
  TapeScope();
  ~TapeScope();
  TapeScope(const TapeScope&) = delete;
  TapeScope& operator=(const TapeScope&) = delete;
  const std::shared_ptr<Tape>& tape() const { return tape_; }

 private:
  std::shared_ptr<Tape> tape_;
  std::shared_ptr<Tape> previous_;
};

namespace detail {
// Replaces the thread's current tape by a new one if `tape` is the current one.
void renew_current_tape_if(const Tape* tape);
}  // namespace detail

}  // namespace pnp
