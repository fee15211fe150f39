// Var<T>: a tensor value plus, when it needs a gradient, a GradSlot where its gradient
// accumulates. Leaves (parameters, inputs) live outside the tape; every op output that needs
// a gradient is recorded as one tape node. See Note [Tape lifetime] and
// docs/architecture.md "How one op is recorded and replayed".
//
// The slot, not the value, is what a node keeps of its inputs: an op saves only the tensors
// its backward reads (flashlight/PyTorch save_for_backward), so values nobody saved are freed
// as soon as the user drops them, even while the tape lives on across a clip of frames.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "autograd/tape.h"
#include "autograd/tensor.h"

namespace pnp {

template <class T>
struct GradSlot {
  Shape shape;                      // the value's shape: every gradient must have it
  Tensor<T> grad;                   // undefined until something accumulates into it
  bool retain_grad = false;         // keep a non-leaf's gradient after its node ran
  std::shared_ptr<TapeState> tape;  // null for leaves
  int64_t node = -1;                // index on `tape` of the node that produced the value
  const char* op = "leaf";          // that node's op
  bool is_leaf() const { return node < 0; }
};

template <class T>
class Var {
 public:
  using Scalar = T;
  Var() = default;
  // A leaf. With requires_grad it is a parameter-like variable whose gradient accumulates.
  explicit Var(Tensor<T> value, bool requires_grad = false);
  static Var parameter(Tensor<T> value) { return Var(std::move(value), true); }

  bool defined() const { return value_.defined(); }
  const Tensor<T>& value() const { return value_; }
  // Mutable access to a leaf's value (optimizer updates, under NoGradGuard). Throws for op outputs.
  // Ops save their inputs' values for backward without copying them (there is no version
  // counter), so change a leaf in place only when no recorded op still holds it: after backward.
  Tensor<T>& mutable_value();
  const Shape& shape() const { return value_.shape(); }
  int64_t dim() const { return value_.dim(); }
  int64_t size(int64_t axis) const { return value_.size(axis); }
  int64_t numel() const { return value_.numel(); }
  T item() const { return value_.item(); }

  bool requires_grad() const { return slot_ != nullptr; }
  bool is_leaf() const { return !slot_ || slot_->is_leaf(); }
  // Which op produced this value ("leaf" for leaves and constants).
  const char* op_name() const { return slot_ ? slot_->op : "leaf"; }
  void set_requires_grad(bool requires_grad);

  bool has_grad() const { return slot_ && slot_->grad.defined(); }
  // The accumulated gradient; throws with a hint when there is none.
  const Tensor<T>& grad() const;
  void set_grad(Tensor<T> grad);  // shape-checked; stores a copy
  Tensor<T>& mutable_grad();      // the accumulated gradient, for in-place edits (clipping)
  void zero_grad();               // drops the gradient (the next backward starts from zero)
  void retain_grad();             // keep this non-leaf's gradient through backward

  // A constant sharing this value: no gradient flows through it.
  Var detach() const { return Var(value_, false); }

  // Reverse-mode backward from this scalar (seed 1) or from a given output gradient.
  // Consumes the tape this value was recorded on (Note [Tape lifetime]).
  void backward() const;
  void backward(const Tensor<T>& grad_output) const;

  const std::shared_ptr<GradSlot<T>>& slot() const { return slot_; }

 private:
  template <class U>
  friend Var<U> make_var(Tensor<U> value, std::shared_ptr<GradSlot<U>> slot);
  Tensor<T> value_;
  std::shared_ptr<GradSlot<T>> slot_;  // null: no gradient needed
};

template <class T>
Var<T> make_var(Tensor<T> value, std::shared_ptr<GradSlot<T>> slot) {
  Var<T> v;
  v.value_ = std::move(value);
  v.slot_ = std::move(slot);
  return v;
}

// Sums `grad` over the axes where `shape` was broadcast, giving a tensor of `shape`. Throws
// naming the op and input when `shape` does not broadcast to grad's shape.
template <class T>
Tensor<T> reduce_to_shape(const Tensor<T>& grad, const Shape& shape, const char* op, int input);

// What a backward closure writes its input gradients into. add() is the one place where
// gradients accumulate (+=), where broadcasting is undone and where shapes are checked.
template <class T>
class GradSink {
 public:
  GradSink(const char* op, std::vector<std::shared_ptr<GradSlot<T>>> inputs) : op_(op), inputs_(std::move(inputs)) {}
  // Does input i need a gradient? Closures skip the work when it does not.
  bool needs(size_t i) const { return i < inputs_.size() && inputs_[i] != nullptr; }
  // Accumulate g into input i (g may have the broadcast shape). An rvalue whose storage is
  // not shared is adopted without a copy.
  void add(size_t i, Tensor<T>&& g);
  void add(size_t i, const Tensor<T>& g);

 private:
  const char* op_;
  std::vector<std::shared_ptr<GradSlot<T>>> inputs_;
};

// The backward of one op: given the gradient of its output, add the gradients of its inputs.
template <class T>
using BackwardFn = std::function<void(const Tensor<T>& grad_output, GradSink<T>& sink)>;

// Records an op: returns a Var holding `value` and, when grad mode is on and some input needs
// a gradient, a tape node running `backward`. The closure must capture only what it reads.
// `op` must be a string literal (it is kept by pointer for error messages).
template <class T>
Var<T> record_op(const char* op, Tensor<T> value, std::initializer_list<const Var<T>*> inputs, BackwardFn<T> backward);
template <class T>
Var<T> record_op(const char* op, Tensor<T> value, const std::vector<Var<T>>& inputs, BackwardFn<T> backward);

// The backward of an op with several outputs: grad_outputs[i] is output i's gradient, an
// undefined tensor when nothing downstream used that output (read it as zero).
template <class T>
using MultiBackwardFn = std::function<void(const std::vector<Tensor<T>>& grad_outputs, GradSink<T>& sink)>;

// Records an op with several outputs (one tape node). Used by fused kernels such as the LSTM cell.
template <class T>
std::vector<Var<T>> record_multi_op(const char* op, std::vector<Tensor<T>> values, const std::vector<Var<T>>& inputs,
                                    MultiBackwardFn<T> backward);

// True when an op with these inputs would be recorded (grad mode on, some input needs grad).
template <class T>
bool any_requires_grad(std::initializer_list<const Var<T>*> inputs);

}  // namespace pnp
