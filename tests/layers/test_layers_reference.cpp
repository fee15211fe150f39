// Layers and optimizers against PyTorch (tests/data/reference_layers.json and
// reference_optim.json from scripts/make_reference.py): outputs, input and parameter
// gradients, running statistics, and 100-step optimizer trajectories, in double.
#include <gtest/gtest.h>

#include "common/reference.h"
#include "layers/conv2d.h"
#include "layers/linear.h"
#include "layers/lstm.h"
#include "layers/norm.h"
#include "layers/optim.h"

using namespace pnp;
using namespace pnp::testing;
using json = nlohmann::json;
using V = Var<double>;
using T = Tensor<double>;

namespace {

void load_params(Module<double>& m, const json& c) {
  for (auto& [name, p] : m.named_parameters()) p->mutable_value().copy_from(reference_tensor<double>(c, "param." + name));
}

void expect_param_grads(Module<double>& m, const json& c, const std::string& what) {
  for (auto& [name, p] : m.named_parameters()) expect_close(p->grad(), reference_tensor<double>(c, "grad." + name), what + " grad." + name);
}

std::string case_name(const json& c) { return c.at("op").get<std::string>() + "/" + c.at("name").get<std::string>(); }

}  // namespace

TEST(ReferenceLayers, LinearMlpConvNorms) {
  const json j = load_reference("reference_layers.json");
  int checked = 0;
  for (const json& c : j.at("cases")) {
    const std::string op = c.at("op"), what = case_name(c);
    const json& a = c.at("attrs");
    std::unique_ptr<Layer<double>> layer;
    if (op == "linear") {
      const T w = reference_tensor<double>(c, "param.weight");
      layer = std::make_unique<Linear<double>>(LinearOptions(w.size(1), w.size(0)).bias(a.value("bias", true)));
    } else if (op == "mlp") {
      const std::string act = a.at("activation");
      layer = std::make_unique<MLP<double>>(MLPOptions(a.at("widths").get<std::vector<int64_t>>())
                                                .activation(act == "relu" ? Activation::ReLU : Activation::LeakyReLU)
                                                .negative_slope(a.value("negative_slope", 0.01)));
    } else if (op == "conv2d_layer") {
      layer = std::make_unique<Conv2d<double>>(
          Conv2dLayerOptions(a.at("in"), a.at("out"), a.at("kernel")).stride(a.at("stride")).padding(a.at("padding")));
    } else if (op == "batchnorm2d") {
      auto bn = std::make_unique<BatchNorm2d<double>>(
          BatchNormOptions(reference_tensor<double>(c, "param.weight").numel()).eps(a.at("eps")).momentum(a.at("momentum")));
      bn->running_mean().copy_from(reference_tensor<double>(c, "buffer.running_mean_before"));
      bn->running_var().copy_from(reference_tensor<double>(c, "buffer.running_var_before"));
      if (a.at("mode") == "eval") bn->eval();
      layer = std::move(bn);
    } else if (op == "groupnorm") {
      layer = std::make_unique<GroupNorm<double>>(
          GroupNormOptions(a.at("groups"), reference_tensor<double>(c, "param.weight").numel()).eps(a.at("eps")));
    } else {
      continue;  // lstm: its own test
    }
    load_params(*layer, c);
    V x = V::parameter(reference_tensor<double>(c, "x"));
    V y = layer->forward(x);
    expect_close(y.value(), reference_tensor<double>(c, "out"), what + " out");
    y.backward(reference_tensor<double>(c, "grad_out"));
    expect_close(x.grad(), reference_tensor<double>(c, "grad_x"), what + " grad_x");
    expect_param_grads(*layer, c, what);
    if (op == "batchnorm2d") {
      auto* bn = static_cast<BatchNorm2d<double>*>(layer.get());
      expect_close(bn->running_mean(), reference_tensor<double>(c, "buffer.running_mean"), what + " running_mean");
      expect_close(bn->running_var(), reference_tensor<double>(c, "buffer.running_var"), what + " running_var");
    }
    ++checked;
  }
  EXPECT_EQ(checked, 9);
}

TEST(ReferenceLayers, LstmRaggedAndFull) {
  const json j = load_reference("reference_layers.json");
  int checked = 0;
  for (const json& c : j.at("cases")) {
    if (c.at("op") != "lstm") continue;
    const std::string what = case_name(c);
    const json& a = c.at("attrs");
    LSTM<double> lstm(LSTMOptions(a.at("input_size"), a.at("hidden_size")));
    load_params(lstm, c);
    V x = V::parameter(reference_tensor<double>(c, "x"));
    const IndexTensor lengths = reference_tensor<int64_t>(c, "lengths");
    LSTMOutput<double> out = lstm.forward(x, a.value("packed", true) ? lengths : IndexTensor());
    expect_close(out.outputs.value(), reference_tensor<double>(c, "out"), what + " out");
    expect_close(out.last_h.value(), reference_tensor<double>(c, "h_last"), what + " h_last");
    V loss =
        sum(out.outputs * V(reference_tensor<double>(c, "grad_out"))) + sum(out.last_h * V(reference_tensor<double>(c, "grad_h_last")));
    if (has_tensor(c, "c_last")) {
      expect_close(out.last_c.value(), reference_tensor<double>(c, "c_last"), what + " c_last");
      loss = loss + sum(out.last_c * V(reference_tensor<double>(c, "grad_c_last")));
    }
    loss.backward();
    expect_close(x.grad(), reference_tensor<double>(c, "grad_x"), what + " grad_x");
    expect_param_grads(lstm, c, what);
    ++checked;
  }
  EXPECT_EQ(checked, 2);
}

TEST(ReferenceOptim, HundredStepTrajectoriesMatchPyTorch) {
  const json j = load_reference("reference_optim.json");
  int checked = 0;
  for (const json& c : j.at("cases")) {
    const std::string what = case_name(c);
    const json& a = c.at("attrs");
    V w = V::parameter(reference_tensor<double>(c, "init.w")), b = V::parameter(reference_tensor<double>(c, "init.b"));
    const V x(reference_tensor<double>(c, "x")), y(reference_tensor<double>(c, "y"));
    std::vector<std::pair<std::string, V*>> params = {{"w", &w}, {"b", &b}};
    std::unique_ptr<Optimizer<double>> opt;
    if (a.at("type") == "adam") {
      const auto betas = a.at("betas").get<std::vector<double>>();
      opt = std::make_unique<Adam<double>>(
          params, AdamOptions(a.at("lr")).betas(betas[0], betas[1]).eps(a.at("eps")).weight_decay(a.at("weight_decay")));
    } else {
      opt = std::make_unique<SGD<double>>(params, SGDOptions(a.at("lr"))
                                                      .momentum(a.at("momentum"))
                                                      .dampening(a.value("dampening", 0.0))
                                                      .weight_decay(a.at("weight_decay"))
                                                      .nesterov(a.at("nesterov")));
    }
    const T traj_w = reference_tensor<double>(c, "traj.w"), traj_b = reference_tensor<double>(c, "traj.b");
    const T losses = reference_tensor<double>(c, "loss");
    const bool clip = a.contains("max_norm");
    StepDecaySchedule schedule;
    if (clip) {
      schedule.base_lr = a.at("lr");
      schedule.total_steps = 100;
      schedule.milestones.clear();
      for (double m : a.at("milestones").get<std::vector<double>>()) schedule.milestones.push_back(m / 100.0);
      schedule.gamma = a.at("gamma");
    }
    for (int64_t step = 0; step < 100; ++step) {
      opt->zero_grad();
      V loss = mean(pow(matmul(x, w) + b - y, 2.0));
      ASSERT_NEAR(loss.item(), losses[step], 1e-12 * std::abs(losses[step]) + 1e-15) << what << " loss at step " << step;
      loss.backward();
      if (clip) {
        const double norm = clip_grad_norm<double>({&w, &b}, a.at("max_norm"));
        ASSERT_NEAR(norm, reference_tensor<double>(c, "grad_norm")[step], 1e-10 * norm) << what << " grad norm " << step;
        opt->set_lr(schedule.lr(step));
        ASSERT_NEAR(opt->lr(), reference_tensor<double>(c, "lr")[step], 1e-15) << what << " lr " << step;
      }
      opt->step();
      for (int64_t i = 0; i < w.numel(); ++i)
        ASSERT_NEAR(w.value()[i], traj_w[step * w.numel() + i], 1e-6 * std::abs(traj_w[step * w.numel() + i]) + 1e-12)
            << what << " w[" << i << "] after step " << step;
      for (int64_t i = 0; i < b.numel(); ++i)
        ASSERT_NEAR(b.value()[i], traj_b[step * b.numel() + i], 1e-6 * std::abs(traj_b[step * b.numel() + i]) + 1e-12)
            << what << " b[" << i << "] after step " << step;
    }
    EXPECT_EQ(opt->step_count(), 100);
    ++checked;
  }
  EXPECT_EQ(checked, 5);
}
