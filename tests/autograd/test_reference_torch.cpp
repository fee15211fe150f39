// Our ops against values produced by PyTorch (scripts/make_reference.py, float64): outputs and
// input gradients for the cotangent grad_out, compared to 1e-10 relative. The files are
// committed in tests/data/, so these tests never need Python.
#include <gtest/gtest.h>

#include "common/reference.h"

using namespace pnp;
using namespace pnp::testing;
using json = nlohmann::json;
using V = Var<double>;
using T = Tensor<double>;

namespace {

// Runs `forward` on leaves made from the named inputs, backpropagates grad_out and compares
// the output and every grad_<input> present in the case.
void check_case(const json& c, const std::vector<std::string>& input_names, const std::function<V(const std::vector<V>&)>& forward) {
  const std::string name = c.at("op").get<std::string>() + "/" + c.at("name").get<std::string>();
  std::vector<V> inputs;
  for (const auto& n : input_names) inputs.push_back(V::parameter(reference_tensor<double>(c, n)));
  V out = forward(inputs);
  expect_close(out.value(), reference_tensor<double>(c, "out"), name + " output");
  out.backward(reference_tensor<double>(c, "grad_out"));
  for (size_t i = 0; i < input_names.size(); ++i) {
    const std::string g = "grad_" + input_names[i];
    if (has_tensor(c, g)) expect_close(inputs[i].grad(), reference_tensor<double>(c, g), name + " " + g);
  }
}

Reduction reduction(const json& c) {
  const std::string r = c.at("attrs").at("reduction");
  return r == "mean" ? Reduction::Mean : r == "sum" ? Reduction::Sum : Reduction::None;
}

}  // namespace

TEST(ReferenceTorch, Conv2d) {
  const json j = load_reference("reference_conv2d.json");
  int cases = 0;
  for (const json& c : j.at("cases")) {
    const json& a = c.at("attrs");
    Conv2dOptions opt;
    opt.stride = a.at("stride").get<std::array<int64_t, 2>>();
    opt.padding = a.at("padding").get<std::array<int64_t, 2>>();
    opt.dilation = a.at("dilation").get<std::array<int64_t, 2>>();
    opt.groups = a.at("groups");
    if (a.at("has_bias"))
      check_case(c, {"x", "weight", "bias"}, [&](const std::vector<V>& v) { return conv2d(v[0], v[1], v[2], opt); });
    else
      check_case(c, {"x", "weight"}, [&](const std::vector<V>& v) { return conv2d(v[0], v[1], V(), opt); });
    ++cases;
  }
  EXPECT_GE(cases, 10);
}

TEST(ReferenceTorch, PoolingAndUpsampling) {
  const json j = load_reference("reference_pool.json");
  int cases = 0;
  for (const json& c : j.at("cases")) {
    const json& a = c.at("attrs");
    const std::string op = c.at("op");
    if (op == "max_pool2d")
      check_case(c, {"x"}, [&](const std::vector<V>& v) {
        return max_pool2d(v[0], a.at("kernel").get<int64_t>(), a.at("stride").get<int64_t>(), a.at("padding").get<int64_t>());
      });
    else if (op == "upsample_nearest")
      check_case(c, {"x"}, [&](const std::vector<V>& v) { return upsample_nearest(v[0], a.at("factor").get<int64_t>()); });
    else if (op == "upsample_bilinear")
      check_case(c, {"x"}, [&](const std::vector<V>& v) {
        return upsample_bilinear(v[0], a.at("factor").get<int64_t>(), a.at("align_corners").get<bool>());
      });
    else
      FAIL() << "unknown op " << op;
    ++cases;
  }
  EXPECT_GE(cases, 10);
}

TEST(ReferenceTorch, BilinearSampleMatchesGridSample) {
  const json j = load_reference("reference_sample.json");
  int cases = 0;
  for (const json& c : j.at("cases")) {
    check_case(c, {"map", "points"}, [](const std::vector<V>& v) { return bilinear_sample(v[0], v[1]); });
    ++cases;
  }
  EXPECT_EQ(cases, 3);
}

TEST(ReferenceTorch, Losses) {
  const json j = load_reference("reference_loss.json");
  int cases = 0;
  for (const json& c : j.at("cases")) {
    const std::string op = c.at("op");
    const json& a = c.at("attrs");
    if (op == "smooth_l1") {
      const T target = reference_tensor<double>(c, "target");
      check_case(c, {"pred"}, [&](const std::vector<V>& v) { return smooth_l1(v[0], target, a.at("beta").get<double>(), reduction(c)); });
    } else if (op == "bce_with_logits") {
      const T targets = reference_tensor<double>(c, "targets"), weights = reference_tensor<double>(c, "weights");
      const MaskTensor mask = reference_tensor<uint8_t>(c, "mask");
      check_case(c, {"logits"}, [&](const std::vector<V>& v) { return bce_with_logits(v[0], targets, weights, mask, reduction(c)); });
      if (c.at("name") == "bce_mean_all_ones")  // all-ones weights and mask: also the no-weights, no-mask path
        check_case(c, {"logits"}, [&](const std::vector<V>& v) { return bce_with_logits(v[0], targets, T(), MaskTensor(), reduction(c)); });
    } else if (op == "softmax_cross_entropy") {
      const IndexTensor labels = reference_tensor<int64_t>(c, "labels");
      check_case(c, {"logits"}, [&](const std::vector<V>& v) {
        return softmax_cross_entropy(v[0], labels, a.at("ignore_index").get<int64_t>(), reduction(c));
      });
    } else if (op == "max_margin") {
      const IndexTensor pairs = reference_tensor<int64_t>(c, "pairs");
      check_case(c, {"scores"}, [&](const std::vector<V>& v) { return max_margin(v[0], pairs, a.at("margin").get<double>()); });
    } else {
      FAIL() << "unknown op " << op;
    }
    ++cases;
  }
  EXPECT_GE(cases, 12);
}
