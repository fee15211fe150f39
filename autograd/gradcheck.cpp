// gradcheck; see gradcheck.h.
#include "autograd/gradcheck.h"

#include <cmath>
#include <sstream>

#include "autograd/allocator.h"
#include "autograd/error.h"

namespace pnp {

namespace {

std::string index_str(const Shape& shape, int64_t flat) {
  Shape index(shape.size());
  for (size_t d = shape.size(); d-- > 0;) {
    index[d] = shape[d] ? flat % shape[d] : 0;
    flat = shape[d] ? flat / shape[d] : 0;
  }
  return shape_str(index);
}

struct Checker {
  const std::string& name;
  const GradcheckFn& fn;
  const std::vector<Tensor<double>>& inputs;
  const GradcheckOptions& opt;
  GradcheckResult result;

  std::string input_name(size_t i) const {
    std::ostringstream out;
    out << "input " << i;
    if (i < opt.input_names.size()) out << " (" << opt.input_names[i] << ")";
    return out.str();
  }
  bool checked(size_t i) const { return i >= opt.differentiable.size() || opt.differentiable[i]; }

  // The function's value with input i replaced (no tape).
  Tensor<double> eval(size_t replaced, const Tensor<double>& value) const {
    NoGradGuard no_grad;
    std::vector<Var<double>> vars;
    for (size_t j = 0; j < inputs.size(); ++j) vars.emplace_back(j == replaced ? value : inputs[j]);
    return fn(vars).value();
  }

  // Leaves for an analytic pass; `preset` (optional) holds gradients to start from.
  std::vector<Var<double>> leaves(const std::vector<Tensor<double>>* preset = nullptr) const {
    std::vector<Var<double>> vars;
    for (size_t j = 0; j < inputs.size(); ++j) {
      vars.emplace_back(inputs[j].clone(), checked(j));
      if (preset && checked(j)) vars.back().set_grad((*preset)[j].clone());
    }
    return vars;
  }

  // Gradients of every checked input for output cotangent v (undefined tensor: no gradient).
  std::vector<Tensor<double>> analytic(const Tensor<double>& v, const std::vector<Tensor<double>>* preset = nullptr) {
    std::vector<Var<double>> vars = leaves(preset);
    {
      PoisonGuard poison;
      Var<double> out = fn(vars);
      if (!out.requires_grad()) return std::vector<Tensor<double>>(inputs.size());
      out.backward(v);
    }
    std::vector<Tensor<double>> grads;
    for (size_t j = 0; j < inputs.size(); ++j) grads.push_back(vars[j].has_grad() ? vars[j].grad() : Tensor<double>());
    return grads;
  }

  bool close(double a, double n) const { return std::abs(a - n) <= opt.atol + opt.rtol * std::abs(n); }

  bool fail(const std::string& message) {
    if (result.ok) {
      result.ok = false;
      result.message = "gradcheck '" + name + "': " + message;
    }
    return false;
  }

  bool compare(const std::string& what, double a, double n) {
    ++result.comparisons;
    if (std::isnan(a)) return fail(what + ": analytic gradient is NaN (an entry the backward never wrote?)");
    if (!close(a, n)) {
      std::ostringstream out;
      out.precision(10);
      out << what << ": analytic " << a << " vs numerical " << n << " (|diff| " << std::abs(a - n) << ")";
      return fail(out.str());
    }
    return true;
  }

  void full_jacobian(size_t i, const Shape& out_shape, const std::vector<std::vector<Tensor<double>>>& rows) {
    const Tensor<double>& x = inputs[i];
    const int64_t n_out = shape_numel(out_shape);
    for (int64_t e = 0; e < x.numel() && result.ok; ++e) {
      Tensor<double> plus = x.clone(), minus = x.clone();
      plus[e] += opt.eps;
      minus[e] -= opt.eps;
      const Tensor<double> fp = eval(i, plus), fm = eval(i, minus);
      for (int64_t o = 0; o < n_out && result.ok; ++o) {
        const double numerical = (fp[o] - fm[o]) / (2 * opt.eps);
        const Tensor<double>& g = rows[size_t(o)][i];
        const double a = g.defined() ? g[e] : 0.0;
        compare(input_name(i) + " element " + index_str(x.shape(), e) + ", output element " + index_str(out_shape, o), a, numerical);
      }
    }
  }

  void projections(size_t i, const Shape& out_shape, Rng& rng) {
    const Tensor<double>& x = inputs[i];
    for (int r = 0; r < opt.projections && result.ok; ++r) {
      const Tensor<double> u = Tensor<double>::normal(x.shape(), rng);
      const Tensor<double> v = Tensor<double>::normal(out_shape, rng);
      Tensor<double> plus = x.clone(), minus = x.clone();
      plus.array() += opt.eps * u.array();
      minus.array() -= opt.eps * u.array();
      const Tensor<double> fp = eval(i, plus), fm = eval(i, minus);
      const double numerical = ((fp.array() - fm.array()) * v.array()).sum() / (2 * opt.eps);
      const Tensor<double> g = analytic(v)[i];
      const double a = g.defined() ? (g.array() * u.array()).sum() : 0.0;
      if (g.defined() && g.array().isNaN().any()) {
        int64_t e = 0;
        while (!std::isnan(g[e])) ++e;
        fail(input_name(i) + " element " + index_str(x.shape(), e) + ": analytic gradient is NaN (an entry the backward never wrote?)");
        return;
      }
      compare(input_name(i) + ", random projection " + std::to_string(r) + " v^T J u", a, numerical);
    }
  }

  void accumulation(const Shape& out_shape, Rng& rng) {
    const Tensor<double> v = Tensor<double>::normal(out_shape, rng);
    std::vector<Tensor<double>> preset;
    for (const auto& x : inputs) preset.push_back(Tensor<double>::normal(x.shape(), rng));
    const std::vector<Tensor<double>> fresh = analytic(v), accumulated = analytic(v, &preset);
    for (size_t i = 0; i < inputs.size() && result.ok; ++i) {
      if (!checked(i)) continue;
      if (!accumulated[i].defined()) {
        fail(input_name(i) + ": the gradient set before backward was dropped");
        return;
      }
      for (int64_t e = 0; e < inputs[i].numel() && result.ok; ++e) {
        const double expected = preset[i][e] + (fresh[i].defined() ? fresh[i][e] : 0.0);
        compare(input_name(i) + " element " + index_str(inputs[i].shape(), e) + ": accumulation (grad before backward + new gradient)",
                accumulated[i][e], expected);
      }
    }
  }

  void run() {
    const Shape out_shape = eval(inputs.size(), Tensor<double>()).shape();
    const int64_t n_out = shape_numel(out_shape);
    Rng rng(opt.seed);
    // Rows of the analytic Jacobian, shared by every input checked in full.
    std::vector<std::vector<Tensor<double>>> rows;
    bool any_full = false;
    for (size_t i = 0; i < inputs.size(); ++i) any_full = any_full || (checked(i) && inputs[i].numel() * n_out <= opt.max_full);
    if (any_full) {
      for (int64_t o = 0; o < n_out; ++o) {
        Tensor<double> v = Tensor<double>::zeros(out_shape);
        v[o] = 1.0;
        rows.push_back(analytic(v));
      }
    }
    for (size_t i = 0; i < inputs.size() && result.ok; ++i) {
      if (!checked(i)) continue;
      if (inputs[i].numel() * n_out <= opt.max_full)
        full_jacobian(i, out_shape, rows);
      else
        projections(i, out_shape, rng);
    }
    if (result.ok) accumulation(out_shape, rng);
  }
};

}  // namespace

GradcheckResult gradcheck(const std::string& name, const GradcheckFn& fn, const std::vector<Tensor<double>>& inputs,
                          const GradcheckOptions& options) {
  Checker checker{name, fn, inputs, options, {}};
  try {
    checker.run();
  } catch (const Error& e) {
    checker.fail(std::string("threw: ") + e.what());
  }
  return checker.result;
}

}  // namespace pnp
