// Module bookkeeping: dotted names in registration order (PyTorch's state_dict keys),
// parameter counts, train/eval, zero_grad, name errors, PyTorch's initialisation bounds.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "layers/conv2d.h"
#include "layers/linear.h"
#include "layers/lstm.h"
#include "layers/norm.h"
#include "layers/sequential.h"

using namespace pnp;

namespace {
struct Block : Module<float> {
  Block() {
    conv = register_module("conv", std::make_shared<Conv2d<float>>(Conv2dLayerOptions(3, 4, 3).padding(1)));
    norm = register_module("norm", std::make_shared<BatchNorm2d<float>>(BatchNormOptions(4)));
  }
  std::shared_ptr<Conv2d<float>> conv;
  std::shared_ptr<BatchNorm2d<float>> norm;
};
struct Net : Module<float> {
  Net() {
    block1 = register_module("block1", std::make_shared<Block>());
    head = register_module("head", std::make_shared<MLP<float>>(MLPOptions({4, 8, 2})));
    scale = &register_parameter("scale", Tensor<float>::ones({1}));
  }
  std::shared_ptr<Block> block1;
  std::shared_ptr<MLP<float>> head;
  Var<float>* scale;
};
}  // namespace

TEST(Module, DottedNamesInRegistrationOrder) {
  Net net;
  std::vector<std::string> names;
  for (auto& [name, p] : net.named_parameters()) names.push_back(name);
  EXPECT_EQ(names, (std::vector<std::string>{"scale", "block1.conv.weight", "block1.conv.bias", "block1.norm.weight", "block1.norm.bias",
                                             "head.fc0.weight", "head.fc0.bias", "head.fc1.weight", "head.fc1.bias"}));
  std::vector<std::string> buffers;
  for (auto& [name, b] : net.named_buffers()) buffers.push_back(name);
  EXPECT_EQ(buffers, (std::vector<std::string>{"block1.norm.running_mean", "block1.norm.running_var", "block1.norm.num_batches_tracked"}));
  EXPECT_EQ(net.parameter_count(), 1 + (4 * 3 * 9 + 4) + (4 + 4) + (8 * 4 + 8) + (2 * 8 + 2));
}

TEST(Module, SequentialUsesIndices) {
  Sequential<float> seq;
  seq.push_back(std::make_shared<Linear<float>>(LinearOptions(3, 5)));
  seq.push_back(std::make_shared<ActivationLayer<float>>(Activation::ReLU));
  seq.push_back(std::make_shared<Linear<float>>(LinearOptions(5, 1).bias(false)));
  std::vector<std::string> names;
  for (auto& [name, p] : seq.named_parameters()) names.push_back(name);
  EXPECT_EQ(names, (std::vector<std::string>{"0.weight", "0.bias", "2.weight"}));
  Var<float> y = seq(Var<float>(Tensor<float>::ones({7, 3})));
  EXPECT_EQ(y.shape(), (Shape{7, 1}));
}

TEST(Module, TrainEvalOnlySwitchesNormalization) {
  Net net;
  net.eval();
  EXPECT_FALSE(net.block1->norm->is_training());
  for (auto& [name, p] : net.named_parameters()) EXPECT_TRUE(p->requires_grad()) << name;
  Rng rng(1);
  Var<float> x(Tensor<float>::normal({2, 3, 5, 5}, rng));
  const Tensor<float> before = net.block1->norm->running_mean().clone();
  net.block1->norm->forward(net.block1->conv->forward(x));
  EXPECT_EQ(net.block1->norm->running_mean().to_vector(), before.to_vector());  // eval: untouched
  net.train();
  net.block1->norm->forward(net.block1->conv->forward(x));
  EXPECT_NE(net.block1->norm->running_mean().to_vector(), before.to_vector());
}

TEST(Module, ZeroGradDropsEveryGradient) {
  Net net;
  Rng rng(2);
  Var<float> x(Tensor<float>::normal({3, 4}, rng));
  sum(net.head->forward(x)).backward();
  EXPECT_TRUE(net.head->named_parameters()[0].second->has_grad());
  net.zero_grad();
  for (auto& [name, p] : net.named_parameters()) EXPECT_FALSE(p->has_grad()) << name;
}

TEST(Module, BadNamesAreErrors) {
  struct Bad : Module<float> {
    void twice() {
      register_parameter("w", Tensor<float>::zeros({1}));
      register_parameter("w", Tensor<float>::zeros({1}));
    }
    void dotted() { register_parameter("a.b", Tensor<float>::zeros({1})); }
  };
  Bad bad;
  EXPECT_THROW(bad.twice(), Error);
  EXPECT_THROW(bad.dotted(), Error);
}

TEST(Module, PyTorchInitialisationBounds) {
  Rng rng(3);
  Linear<float> lin(LinearOptions(64, 32), &rng);
  const float bound = 1.0f / std::sqrt(64.0f);
  float lo = 1, hi = -1;
  for (int64_t i = 0; i < lin.weight().numel(); ++i) {
    lo = std::min(lo, lin.weight().value()[i]);
    hi = std::max(hi, lin.weight().value()[i]);
  }
  EXPECT_GE(lo, -bound);
  EXPECT_LE(hi, bound);
  EXPECT_LT(lo, -0.9f * bound);  // the whole range is used
  EXPECT_GT(hi, 0.9f * bound);
  LSTM<float> lstm(LSTMOptions(8, 16), &rng);
  for (auto& [name, p] : lstm.named_parameters())
    for (int64_t i = 0; i < p->numel(); ++i) ASSERT_LE(std::abs(p->value()[i]), 0.25f) << name;
}

TEST(Module, ShapeErrorsNameTheLayer) {
  Linear<float> lin(LinearOptions(4, 2));
  try {
    lin(Var<float>(Tensor<float>::zeros({3, 5})));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("linear"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[3, 5]"), std::string::npos) << e.what();
  }
  BatchNorm2d<float> bn(BatchNormOptions(3));
  EXPECT_THROW(bn(Var<float>(Tensor<float>::zeros({1, 4, 2, 2}))), Error);
}
