// Var, gradient accumulation, op recording and backward; see var.h and Note [Tape lifetime].
#include "autograd/var.h"

#include "autograd/error.h"

namespace pnp {

template <class T>
Var<T>::Var(Tensor<T> value, bool requires_grad) : value_(std::move(value)) {
  if (requires_grad) set_requires_grad(true);
}

template <class T>
Tensor<T>& Var<T>::mutable_value() {
  PNP_CHECK(is_leaf(), "Var::mutable_value: this is the output of op '", op_name(),
            "'; only leaves may be changed in place (and only once no recorded op still saves them)");
  return value_;
}

template <class T>
void Var<T>::set_requires_grad(bool requires_grad) {
  PNP_CHECK(is_leaf(), "Var::set_requires_grad: only leaves can change; this value comes from op '", op_name(), "' (use detach())");
  if (requires_grad && !slot_) {
    slot_ = std::make_shared<GradSlot<T>>();
    slot_->shape = value_.shape();
  } else if (!requires_grad) {
    slot_.reset();
  }
}

template <class T>
const Tensor<T>& Var<T>::grad() const {
  PNP_CHECK(slot_, "Var::grad: this variable does not require a gradient");
  PNP_CHECK(slot_->grad.defined(), "Var::grad: no gradient for ", slot_->is_leaf() ? "leaf" : "output of op '",
            slot_->is_leaf() ? "" : slot_->op, slot_->is_leaf() ? "" : "'",
            slot_->is_leaf() ? " (backward has not reached it yet, or zero_grad() dropped it)"
                             : " (gradients of op outputs are freed during backward; call retain_grad() first)");
  return slot_->grad;
}

template <class T>
Tensor<T>& Var<T>::mutable_grad() {
  grad();  // the same checks and messages
  return slot_->grad;
}

template <class T>
void Var<T>::set_grad(Tensor<T> grad) {
  PNP_CHECK(slot_, "Var::set_grad: this variable does not require a gradient");
  check_same_shape(grad.shape(), slot_->shape, "Var::set_grad", "gradient and value");
  slot_->grad = grad.clone();  // own copy: backward accumulates into it in place
}

template <class T>
void Var<T>::zero_grad() {
  if (slot_) slot_->grad = Tensor<T>();
}

template <class T>
void Var<T>::retain_grad() {
  if (slot_) slot_->retain_grad = true;
}

template <class T>
void Var<T>::backward() const {
  PNP_CHECK(defined() && numel() == 1, "backward(): called without an output gradient on a value of shape ", shape_str(shape()),
            "; only a scalar seeds itself with 1, otherwise pass backward(grad_output)");
  backward(Tensor<T>::ones(shape()));
}

template <class T>
void Var<T>::backward(const Tensor<T>& grad_output) const {
  PNP_CHECK(slot_,
            "backward(): this value does not require a gradient (no input required one, or it was "
            "computed under NoGradGuard)");
  check_same_shape(grad_output.shape(), shape(), "backward", "output gradient and output");
  if (slot_->is_leaf()) {
    GradSink<T>("backward", {slot_}).add(0, grad_output);
    return;
  }
  const TapeState& state = *slot_->tape;
  PNP_CHECK(!state.released, "backward(): the tape that recorded op '", slot_->op,
            "' has already run "
            "backward and released its saved tensors; run the forward pass again (see Note [Tape lifetime])");
  PNP_CHECK(state.tape, "backward(): the tape that recorded op '", slot_->op,
            "' no longer exists (its TapeScope "
            "ended); see Note [Tape lifetime]");
  const std::shared_ptr<Tape> tape = state.tape->shared_from_this();  // alive while it runs
  // The seed is only read (by this value's node), never accumulated into: nothing recorded
  // later runs in this backward. So it is shared, not copied.
  if (!slot_->grad.defined())
    slot_->grad = grad_output;
  else
    GradSink<T>("backward", {slot_}).add(0, grad_output);
  NoGradGuard no_grad;  // backward computations are not recorded (no double backward)
  tape->run_backward(slot_->node);
}

template <class T>
Tensor<T> reduce_to_shape(const Tensor<T>& grad, const Shape& shape, const char* op, int input) {
  const Shape& from = grad.shape();
  if (from == shape) return grad;
  PNP_CHECK(shape.size() <= from.size() && shape_numel(shape) <= grad.numel(), "op '", op, "': gradient for input ", input, " has shape ",
            shape_str(from), " but the input has shape ", shape_str(shape));
  const size_t offset = from.size() - shape.size();
  for (size_t i = 0; i < shape.size(); ++i) {
    PNP_CHECK(shape[i] == from[offset + i] || shape[i] == 1, "op '", op, "': gradient for input ", input, " has shape ", shape_str(from),
              ", which input shape ", shape_str(shape), " does not broadcast to");
  }
  Tensor<T> out = Tensor<T>::zeros(shape);
  const std::vector<int64_t> dst_strides = broadcast_strides(shape, from);
  const int64_t rank = int64_t(from.size());
  // Walk the gradient row by row (last axis contiguous), adding each element where it came from.
  const int64_t inner = rank ? from.back() : 1;
  const int64_t inner_stride = rank ? dst_strides.back() : 0;
  const int64_t rows = inner ? grad.numel() / inner : 0;
  std::vector<int64_t> index(size_t(std::max<int64_t>(rank - 1, 0)), 0);
  const T* src = grad.data();
  T* dst = out.data();
  for (int64_t r = 0; r < rows; ++r) {
    int64_t base = 0;
    for (int64_t a = 0; a < rank - 1; ++a) base += index[size_t(a)] * dst_strides[size_t(a)];
    const T* row = src + r * inner;
    if (inner_stride == 0) {
      T acc = 0;
      for (int64_t j = 0; j < inner; ++j) acc += row[j];
      dst[base] += acc;
    } else {
      for (int64_t j = 0; j < inner; ++j) dst[base + j] += row[j];
    }
    for (int64_t a = rank - 2; a >= 0; --a) {
      if (++index[size_t(a)] < from[size_t(a)]) break;
      index[size_t(a)] = 0;
    }
  }
  return out;
}

template <class T>
void GradSink<T>::add(size_t i, Tensor<T>&& moved) {
  if (!needs(i)) return;
  Tensor<T> g = std::move(moved);  // the caller's handle is empty from here on
  GradSlot<T>& slot = *inputs_[i];
  Tensor<T> reduced = reduce_to_shape(g, slot.shape, op_, int(i));
  if (!slot.grad.defined()) {
    // Adopt the tensor when nobody else holds its storage (only `g` and `reduced` may);
    // otherwise copy, so later accumulation here never writes into another tensor.
    const long owners = reduced.shares_storage_with(g) ? 2 : 1;
    slot.grad = reduced.storage_use_count() <= owners ? std::move(reduced) : reduced.clone();
    return;
  }
  slot.grad.array() += reduced.array();
}

template <class T>
void GradSink<T>::add(size_t i, const Tensor<T>& g) {
  if (!needs(i)) return;
  GradSlot<T>& slot = *inputs_[i];
  if (!slot.grad.defined()) {
    Tensor<T> reduced = reduce_to_shape(g, slot.shape, op_, int(i));
    slot.grad = reduced.shares_storage_with(g) ? reduced.clone() : std::move(reduced);
    return;
  }
  slot.grad.array() += reduce_to_shape(g, slot.shape, op_, int(i)).array();
}

template <class T>
static void check_input_tape(const GradSlot<T>& slot, const char* op, size_t index, const Tape* tape) {
  if (slot.is_leaf()) return;
  const TapeState& producer = *slot.tape;
  PNP_CHECK(!producer.released, "op '", op, "': input ", index, " was produced by op '", slot.op,
            "' on a tape that has already run backward; detach() it to use its value as a constant, or run "
            "the forward pass again (see Note [Tape lifetime])");
  PNP_CHECK(producer.tape, "op '", op, "': input ", index, " was produced by op '", slot.op,
            "' on a tape that no longer exists (its TapeScope ended); detach() it to use it as a constant");
  PNP_CHECK(producer.tape == tape, "op '", op, "': input ", index, " was produced by op '", slot.op, "' on tape #", producer.id,
            " but the current tape is #", tape->id(), "; one backward cannot span two tapes (detach() it)");
}

template <class T>
static Var<T> record_impl(const char* op, Tensor<T> value, std::vector<std::shared_ptr<GradSlot<T>>> slots, BackwardFn<T> backward) {
  bool any = false;
  for (const auto& s : slots) any = any || s != nullptr;
  if (!any || !GradMode::enabled()) return Var<T>(std::move(value), false);
  std::shared_ptr<Tape> tape = Tape::current();
  for (size_t i = 0; i < slots.size(); ++i)
    if (slots[i]) check_input_tape(*slots[i], op, i, tape.get());
  auto out = std::make_shared<GradSlot<T>>();
  out->shape = value.shape();
  out->tape = tape->state();
  out->op = op;
  // The node owns its output's slot (the slot points back to the tape only weakly, so there
  // is no cycle): consumers' closures are freed before this node runs, but the gradient they
  // accumulated must survive until it does.
  out->node = tape->push(op, [slot = out, sink = GradSink<T>(op, std::move(slots)), fn = std::move(backward)]() mutable {
    if (!slot->grad.defined()) return;  // nothing downstream needed this output
    fn(slot->grad, sink);
    if (!slot->retain_grad) slot->grad = Tensor<T>();
  });
  return make_var(std::move(value), std::move(out));
}

template <class T>
Var<T> record_op(const char* op, Tensor<T> value, std::initializer_list<const Var<T>*> inputs, BackwardFn<T> backward) {
  std::vector<std::shared_ptr<GradSlot<T>>> slots;
  slots.reserve(inputs.size());
  for (const Var<T>* v : inputs) slots.push_back(v ? v->slot() : nullptr);
  return record_impl(op, std::move(value), std::move(slots), std::move(backward));
}

template <class T>
Var<T> record_op(const char* op, Tensor<T> value, const std::vector<Var<T>>& inputs, BackwardFn<T> backward) {
  std::vector<std::shared_ptr<GradSlot<T>>> slots;
  slots.reserve(inputs.size());
  for (const Var<T>& v : inputs) slots.push_back(v.slot());
  return record_impl(op, std::move(value), std::move(slots), std::move(backward));
}

template <class T>
std::vector<Var<T>> record_multi_op(const char* op, std::vector<Tensor<T>> values, const std::vector<Var<T>>& inputs,
                                    MultiBackwardFn<T> backward) {
  std::vector<std::shared_ptr<GradSlot<T>>> slots;
  bool any = false;
  for (const Var<T>& v : inputs) {
    slots.push_back(v.slot());
    any = any || v.slot() != nullptr;
  }
  std::vector<Var<T>> outputs;
  if (!any || !GradMode::enabled()) {
    for (Tensor<T>& value : values) outputs.emplace_back(std::move(value), false);
    return outputs;
  }
  std::shared_ptr<Tape> tape = Tape::current();
  for (size_t i = 0; i < slots.size(); ++i)
    if (slots[i]) check_input_tape(*slots[i], op, i, tape.get());
  std::vector<std::shared_ptr<GradSlot<T>>> out_slots;
  for (const Tensor<T>& value : values) {
    auto out = std::make_shared<GradSlot<T>>();
    out->shape = value.shape();
    out->tape = tape->state();
    out->op = op;
    out_slots.push_back(out);
  }
  // As in record_impl, the node owns its outputs' slots.
  const int64_t node = tape->push(op, [out_slots, sink = GradSink<T>(op, std::move(slots)), fn = std::move(backward)]() mutable {
    bool any_grad = false;
    std::vector<Tensor<T>> grads;
    for (const auto& s : out_slots) {
      grads.push_back(s->grad);
      any_grad = any_grad || s->grad.defined();
    }
    if (!any_grad) return;
    fn(grads, sink);
    for (const auto& s : out_slots)
      if (!s->retain_grad) s->grad = Tensor<T>();
  });
  for (size_t i = 0; i < values.size(); ++i) {
    out_slots[i]->node = node;
    outputs.push_back(make_var(std::move(values[i]), out_slots[i]));
  }
  return outputs;
}

template <class T>
bool any_requires_grad(std::initializer_list<const Var<T>*> inputs) {
  if (!GradMode::enabled()) return false;
  for (const Var<T>* v : inputs)
    if (v && v->requires_grad()) return true;
  return false;
}

#define PNP_INSTANTIATE_VAR(T)                                                                            \
  template class Var<T>;                                                                                  \
  template class GradSink<T>;                                                                             \
  template Tensor<T> reduce_to_shape(const Tensor<T>&, const Shape&, const char*, int);                   \
  template Var<T> record_op(const char*, Tensor<T>, std::initializer_list<const Var<T>*>, BackwardFn<T>); \
  template Var<T> record_op(const char*, Tensor<T>, const std::vector<Var<T>>&, BackwardFn<T>);           \
  template bool any_requires_grad(std::initializer_list<const Var<T>*>);                                  \
  template std::vector<Var<T>> record_multi_op(const char*, std::vector<Tensor<T>>, const std::vector<Var<T>>&, MultiBackwardFn<T>);
PNP_INSTANTIATE_VAR(float)
PNP_INSTANTIATE_VAR(double)

}  // namespace pnp
