// Every layer's gradient, with respect to its input and each of its parameters, in double.
#include <gtest/gtest.h>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "layers/conv2d.h"
#include "layers/linear.h"
#include "layers/lstm.h"
#include "layers/norm.h"
#include "layers/sequential.h"

using namespace pnp;
using V = Var<double>;
using T = Tensor<double>;
using Vs = std::vector<V>;

namespace {

// Gradcheck of `forward` over the input and every parameter of `m`: gradcheck's leaves are
// put in place of the module's parameters before each call.
void check_module(const std::string& name, Module<double>& m, const std::function<V(const V&)>& forward, const T& x) {
  std::vector<std::pair<std::string, V*>> params = m.named_parameters();
  std::vector<T> inputs = {x};
  GradcheckOptions options;
  options.input_names.push_back("x");
  for (auto& [pname, p] : params) {
    inputs.push_back(p->value().clone());
    options.input_names.push_back(pname);
  }
  const GradcheckResult r = gradcheck(
      name,
      [&](const Vs& v) {
        for (size_t i = 0; i < params.size(); ++i) *params[i].second = v[i + 1];
        return forward(v[0]);
      },
      inputs, options);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.comparisons, 0);
}

T randn(const Shape& s, uint64_t seed) {
  Rng rng(seed);
  return T::normal(s, rng);
}

}  // namespace

TEST(GradcheckLayers, LinearAndMlp) {
  Rng rng(1);
  Linear<double> lin(LinearOptions(4, 3), &rng);
  check_module(
      "Linear", lin, [&](const V& x) { return lin(x); }, randn({5, 4}, 2));
  MLP<double> mlp(MLPOptions({4, 6, 5, 2}).activation(Activation::Tanh), &rng);
  check_module(
      "MLP tanh", mlp, [&](const V& x) { return mlp(x); }, randn({3, 4}, 3));
  MLP<double> mlp_bn(MLPOptions({3, 5, 2}).activation(Activation::Sigmoid).norm(Norm::Batch), &rng);
  check_module(
      "MLP with batch norm", mlp_bn, [&](const V& x) { return mlp_bn(x); }, randn({6, 3}, 4));
  MLP<double> mlp_gn(MLPOptions({3, 4, 2}).activation(Activation::Tanh).norm(Norm::Group).norm_groups(2), &rng);
  check_module(
      "MLP with group norm", mlp_gn, [&](const V& x) { return mlp_gn(x); }, randn({3, 3}, 5));
}

TEST(GradcheckLayers, ConvNormsSequential) {
  Rng rng(6);
  Conv2d<double> conv(Conv2dLayerOptions(2, 3, 3).stride(2).padding(1), &rng);
  check_module(
      "Conv2d", conv, [&](const V& x) { return conv(x); }, randn({1, 2, 5, 5}, 7));
  BatchNorm2d<double> bn(BatchNormOptions(3));
  check_module(
      "BatchNorm2d train", bn, [&](const V& x) { return bn(x); }, randn({2, 3, 2, 3}, 8));
  bn.eval();
  check_module(
      "BatchNorm2d eval", bn, [&](const V& x) { return bn(x); }, randn({2, 3, 2, 3}, 9));
  GroupNorm<double> gn(GroupNormOptions(2, 4));
  check_module(
      "GroupNorm", gn, [&](const V& x) { return gn(x); }, randn({2, 4, 2, 2}, 10));
  Sequential<double> seq;
  seq.push_back(std::make_shared<Conv2d<double>>(Conv2dLayerOptions(2, 2, 1), &rng));
  seq.push_back(std::make_shared<ActivationLayer<double>>(Activation::Tanh));
  seq.push_back(std::make_shared<GroupNorm<double>>(GroupNormOptions(1, 2)));
  check_module(
      "Sequential", seq, [&](const V& x) { return seq(x); }, randn({1, 2, 3, 3}, 11));
}

TEST(GradcheckLayers, LstmWithRaggedLengths) {
  Rng rng(12);
  LSTM<double> lstm(LSTMOptions(3, 4), &rng);
  const IndexTensor lengths = IndexTensor::from_data({3}, {4, 1, 3});
  check_module(
      "LSTM ragged (every step's output, last h and last c)", lstm,
      [&](const V& x) {
        LSTMOutput<double> out = lstm.forward(x, lengths);
        return concat(std::vector<V>{reshape(out.outputs, {3, 16}), out.last_h, out.last_c * 0.5}, 1);
      },
      randn({3, 4, 3}, 13));
}
