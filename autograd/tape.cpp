// Tape, grad mode and tape scopes; see tape.h and Note [Tape lifetime].
#include "autograd/tape.h"

#include <atomic>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {
thread_local bool grad_mode_enabled = true;
thread_local std::shared_ptr<Tape> current_tape;
std::atomic<uint64_t> next_tape_id{1};
}  // namespace

bool GradMode::enabled() { return grad_mode_enabled; }
void GradMode::set_enabled(bool enabled) { grad_mode_enabled = enabled; }

Tape::Tape() : state_(std::make_shared<TapeState>()) {
  state_->id = next_tape_id++;
  state_->tape = this;
}

Tape::~Tape() { state_->tape = nullptr; }

std::shared_ptr<Tape> Tape::current() {
  // A released tape is never current again (a TapeScope may restore one that ran backward meanwhile).
  if (!current_tape || current_tape->released()) current_tape = std::make_shared<Tape>();
  return current_tape;
}

int64_t Tape::push(const char* op, std::function<void()> backward) {
  PNP_CHECK(!released(), "op '", op, "': recording onto tape #", id(), " which has already run backward; see Note [Tape lifetime]");
  nodes_.push_back(Node{op, std::move(backward)});
  return int64_t(nodes_.size()) - 1;
}

void Tape::run_backward(int64_t from) {
  PNP_CHECK(!released(), "backward: tape #", id(),
            " has already run backward and released its saved tensors; "
            "run the forward pass again (see Note [Tape lifetime])");
  try {
    for (int64_t i = from; i >= 0; --i) {
      Node& node = nodes_[size_t(i)];
      if (node.backward) {
        const ProfileScope scope(node.op, ProfilePhase::kBackward);
        node.backward();
      }
      node.backward = nullptr;  // frees the closure and every tensor it saved
    }
  } catch (...) {
    release();
    throw;
  }
  release();
}

void Tape::release() {
  nodes_.clear();
  nodes_.shrink_to_fit();
  state_->released = true;
  detail::renew_current_tape_if(this);
}

void detail::renew_current_tape_if(const Tape* tape) {
  if (current_tape.get() == tape) current_tape = std::make_shared<Tape>();
}

TapeScope::TapeScope() : tape_(std::make_shared<Tape>()), previous_(Tape::current()) { current_tape = tape_; }

TapeScope::~TapeScope() { current_tape = previous_; }

}  // namespace pnp
