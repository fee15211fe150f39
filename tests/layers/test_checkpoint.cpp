// HDF5 checkpoints (round trip, strict and partial loading, crash safety, bad files) and
// determinism of training (one seed, one result; save -> load -> continue = uninterrupted).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "autograd/atomic_file.h"
#include "autograd/autograd.h"
#include "layers/checkpoint.h"
#include "layers/conv2d.h"
#include "layers/init.h"
#include "layers/linear.h"
#include "layers/lstm.h"
#include "layers/norm.h"
#include "layers/optim.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

// A small conv + LSTM model: conv features of each frame of a sequence, pooled, fed to an LSTM.
struct TinyModel : Module<float> {
  explicit TinyModel(int64_t hidden = 8, uint64_t seed = 1) {
    Rng rng(seed);
    conv = register_module("conv", std::make_shared<Conv2d<float>>(Conv2dLayerOptions(2, 4, 3).padding(1), &rng));
    norm = register_module("norm", std::make_shared<BatchNorm2d<float>>(BatchNormOptions(4)));
    lstm = register_module("lstm", std::make_shared<LSTM<float>>(LSTMOptions(4, hidden), &rng));
    head = register_module("head", std::make_shared<Linear<float>>(LinearOptions(hidden, 1), &rng));
  }
  // frames [B * T, 2, 6, 6] -> [B, 1]
  Var<float> forward(const Var<float>& frames, int64_t b, int64_t t) {
    Var<float> f = relu(norm->forward(conv->forward(frames)));  // [B*T, 4, 6, 6]
    Var<float> pooled = mean(reshape(f, {b, t, 4, 36}), -1);    // [B, T, 4]
    return head->forward(lstm->forward(pooled).last_h);         // [B, 1]
  }
  std::shared_ptr<Conv2d<float>> conv;
  std::shared_ptr<BatchNorm2d<float>> norm;
  std::shared_ptr<LSTM<float>> lstm;
  std::shared_ptr<Linear<float>> head;
};

struct Batch {
  Tensor<float> frames, target;
};

Batch make_batch(Rng& rng) { return {Tensor<float>::normal({3 * 4, 2, 6, 6}, rng), Tensor<float>::normal({3, 1}, rng)}; }

// `steps` Adam steps from `start`, drawing batches from `rng`.
void train(TinyModel& model, Adam<float>& opt, Rng& rng, int64_t start, int64_t steps) {
  for (int64_t s = start; s < start + steps; ++s) {
    Batch batch = make_batch(rng);
    opt.zero_grad();
    Var<float> loss = smooth_l1(model.forward(Var<float>(batch.frames), 3, 4), batch.target, 1.0);
    loss.backward();
    clip_grad_norm(model.parameters(), 5.0);
    opt.step();
  }
}

std::vector<float> flat_params(TinyModel& m) {
  std::vector<float> out;
  for (auto& [name, p] : m.named_parameters())
    for (int64_t i = 0; i < p->numel(); ++i) out.push_back(p->value()[i]);
  for (auto& [name, b] : m.named_buffers())
    for (int64_t i = 0; i < b->numel(); ++i) out.push_back((*b)[i]);
  return out;
}

// A directory of this test process's own, removed when the process ends.
struct TempDir {
  fs::path path = fs::temp_directory_path() / ("pnp_ckpt_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

std::string temp_path(const std::string& name) {
  static TempDir dir;
  fs::create_directories(dir.path);
  return (dir.path / name).string();
}

}  // namespace

TEST(Checkpoint, RoundTripRestoresModelOptimizerAndMeta) {
  TinyModel model;
  Adam<float> opt(model.named_parameters(), AdamOptions(1e-2));
  Rng rng(5);
  train(model, opt, rng, 0, 3);
  CheckpointMeta meta{3, rng.state(), R"({"model": {"hidden": 8}})"};
  const std::string path = temp_path("round_trip.h5");
  save_checkpoint(path, model, &opt, meta);

  TinyModel other(8, 99);
  Adam<float> other_opt(other.named_parameters(), AdamOptions(1.0));
  CheckpointMeta read;
  const CheckpointLoadReport report = load_checkpoint(path, other, &other_opt, &read);
  EXPECT_TRUE(report.optimizer_loaded);
  EXPECT_TRUE(report.missing.empty() && report.unexpected.empty() && report.shape_mismatches.empty());
  EXPECT_EQ(flat_params(other), flat_params(model));
  EXPECT_EQ(read.step, 3);
  EXPECT_EQ(read.rng_state, rng.state());
  EXPECT_EQ(read.config_json, meta.config_json);
  EXPECT_EQ(other_opt.step_count(), 3);
  EXPECT_DOUBLE_EQ(other_opt.lr(), 1e-2);
  auto a = opt.named_state(), b = other_opt.named_state();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].first, b[i].first);
    EXPECT_EQ(a[i].second->to_vector(), b[i].second->to_vector()) << a[i].first;
  }
  int files = 0;  // nothing but the checkpoints of this directory: no temporary left
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path())) files += e.path().extension() == ".tmp";
  EXPECT_EQ(files, 0);
}

TEST(Checkpoint, StrictLoadNamesEveryMismatch) {
  TinyModel model(8);
  const std::string path = temp_path("strict.h5");
  save_checkpoint<float>(path, model, nullptr, {});
  TinyModel wider(16);  // lstm and head shapes differ
  try {
    load_checkpoint<float>(path, wider, nullptr, nullptr, true);
    FAIL() << "strict load should fail";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("lstm.weight_ih_l0: file [32, 4] vs model [64, 4]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("head.weight"), std::string::npos) << msg;
  }
  // Not strict: what matches is loaded, the rest is reported.
  const CheckpointLoadReport report = load_checkpoint<float>(path, wider, nullptr, nullptr, false);
  EXPECT_FALSE(report.shape_mismatches.empty());
  EXPECT_NE(std::find(report.loaded.begin(), report.loaded.end(), "conv.weight"), report.loaded.end());
  EXPECT_EQ(wider.conv->named_parameters()[0].second->value().to_vector(), model.conv->named_parameters()[0].second->value().to_vector());
  EXPECT_NE(report.summary().find("shape mismatch"), std::string::npos);
}

TEST(Checkpoint, PartialLoadReportsMissingAndUnexpected) {
  struct Small : Module<float> {
    Small() { conv = register_module("conv", std::make_shared<Conv2d<float>>(Conv2dLayerOptions(2, 4, 3).padding(1))); }
    std::shared_ptr<Conv2d<float>> conv;
  };
  Small detector;
  const std::string path = temp_path("partial.h5");
  save_checkpoint<float>(path, detector, nullptr, {});
  TinyModel full;  // has conv plus more
  const CheckpointLoadReport report = load_checkpoint<float>(path, full, nullptr, nullptr, false);
  EXPECT_EQ(report.loaded, (std::vector<std::string>{"conv.weight", "conv.bias"}));
  EXPECT_FALSE(report.missing.empty());
  EXPECT_THROW(load_checkpoint<float>(path, full, nullptr, nullptr, true), Error);
  // And the other way round: entries of the file the model does not have.
  save_checkpoint<float>(path, full, nullptr, {});
  const CheckpointLoadReport back = load_checkpoint<float>(path, detector, nullptr, nullptr, false);
  EXPECT_FALSE(back.unexpected.empty());
}

// A load of some modules alone: the others are left as they are, in the model and in the file,
// even where their shapes differ (an end-to-end model's detector from a model of other heads).
TEST(Checkpoint, ALoadOfSomeModulesLeavesTheOthersAlone) {
  TinyModel source(8, 1), other_heads(16, 2);  // the LSTM and the head differ in shape
  const std::string path = temp_path("modules.h5");
  save_checkpoint<float>(path, source, nullptr, {});
  const Tensor<float> lstm_before = other_heads.named_parameters()[2].second->value().clone();
  EXPECT_THROW(load_checkpoint<float>(path, other_heads, nullptr, nullptr, true), Error);
  const CheckpointLoadReport r = load_checkpoint<float>(path, other_heads, nullptr, nullptr, true, {"conv", "norm"});
  EXPECT_TRUE(r.shape_mismatches.empty() && r.missing.empty() && r.unexpected.empty());
  for (const std::string& name : r.loaded) EXPECT_TRUE(name.rfind("conv.", 0) == 0 || name.rfind("norm.", 0) == 0) << name;
  const auto src = source.named_parameters(), dst = other_heads.named_parameters();
  for (int64_t i = 0; i < src[0].second->value().numel(); ++i)
    EXPECT_EQ(src[0].second->value().data()[i], dst[0].second->value().data()[i]);
  const Tensor<float>& lstm_after = other_heads.named_parameters()[2].second->value();
  for (int64_t i = 0; i < lstm_after.numel(); ++i) EXPECT_EQ(lstm_after.data()[i], lstm_before.data()[i]);
  size_t selected = 0;  // conv's weight and bias, norm's weight, bias and running statistics
  for (const auto& [name, p] : other_heads.named_parameters()) selected += name.rfind("conv.", 0) == 0 || name.rfind("norm.", 0) == 0;
  for (const auto& [name, b] : other_heads.named_buffers()) selected += name.rfind("conv.", 0) == 0 || name.rfind("norm.", 0) == 0;
  EXPECT_EQ(r.loaded.size(), selected);
}

TEST(Checkpoint, BadFilesAreClearErrors) {
  TinyModel model;
  const std::string missing = temp_path("does_not_exist.h5");
  try {
    load_checkpoint<float>(missing, model, nullptr, nullptr);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not found"), std::string::npos) << e.what();
  }
  const std::string good = temp_path("good.h5"), truncated = temp_path("truncated.h5");
  save_checkpoint<float>(good, model, nullptr, {});
  {
    std::ifstream in(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream out(truncated, std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size() / 2));
  }
  EXPECT_THROW(load_checkpoint<float>(truncated, model, nullptr, nullptr), Error);
  EXPECT_THROW(save_checkpoint<float>("/nonexistent_dir/x.h5", model, nullptr, {}), Error);
}

TEST(Checkpoint, CrashMidWriteNeverBreaksTheCheckpoint) {
  // A child saves a ~4 MB model over the same path again and again; after its first save we kill
  // it at varying moments. Whatever the moment, the file at the path must load and be one
  // complete version.
  struct Big : Module<float> {
    Big() { w = &register_parameter("w", Tensor<float>::zeros({1 << 20})); }
    Var<float>* w;
  };
  const std::string path = temp_path("crash.h5");
  {
    Big first;
    save_checkpoint<float>(path, first, nullptr, {0, {}, "{}"});
  }
  int64_t newest = 0;
  for (int attempt = 0; attempt < 5; ++attempt) {
    int saved[2];
    ASSERT_EQ(::pipe(saved), 0);
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      ::close(saved[0]);
      Big big;
      for (int64_t version = 1;; ++version) {
        big.w->mutable_value().fill(float(version));
        save_checkpoint<float>(path, big, nullptr, {version, {}, "{}"});
        const char done = 1;
        if (version == 1 && ::write(saved[1], &done, 1) != 1) std::_Exit(2);
      }
    }
    ::close(saved[1]);
    char done = 0;
    ASSERT_EQ(::read(saved[0], &done, 1), 1) << "the child died before its first save";  // one save completed: now kill mid-way
    ::close(saved[0]);
    ::usleep(useconds_t(3000 + 17000 * attempt));
    ::kill(child, SIGKILL);
    ::waitpid(child, nullptr, 0);
    Big loaded;
    CheckpointMeta meta;
    ASSERT_NO_THROW(load_checkpoint<float>(path, loaded, nullptr, &meta)) << "attempt " << attempt;
    const Tensor<float>& w = loaded.w->value();
    for (int64_t i = 0; i < w.numel(); i += 4099) ASSERT_EQ(w[i], float(meta.step)) << "a torn checkpoint";
    ASSERT_EQ(w[w.numel() - 1], float(meta.step));
    newest = std::max(newest, meta.step);
  }
  EXPECT_GT(newest, 0) << "the child never completed a save: the kills tested nothing";
}

// A model with a distinctive weight pattern (to find its bytes in the file) and a scalar parameter.
struct Marked : Module<float> {
  Marked() {
    Tensor<float> w = Tensor<float>::zeros({64, 16});
    for (int64_t i = 0; i < w.numel(); ++i) w[i] = 1000.0f + float(i) * 0.125f;
    weight = &register_parameter("weight", w);
    Tensor<float> s = Tensor<float>::zeros({});
    s.data()[0] = 3.5f;
    scale = &register_parameter("scale", s);
  }
  Var<float>* weight;
  Var<float>* scale;
};

TEST(Checkpoint, FlippedBytesInAWeightAreAnErrorNamingTheDataset) {
  const std::string path = temp_path("marked.h5"), bad = temp_path("marked_flipped.h5");
  Marked model;
  save_checkpoint<float>(path, model, nullptr, {});
  {
    Marked back;  // a round trip first, the scalar included
    back.scale->mutable_value().data()[0] = 0;
    load_checkpoint<float>(path, back, nullptr, nullptr);
    EXPECT_EQ(back.scale->value().shape(), Shape{});
    EXPECT_EQ(back.scale->value().data()[0], 3.5f);
  }
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  const float marker = 1000.0f + 500 * 0.125f;  // element 500 of weight
  const size_t at = bytes.find(std::string(reinterpret_cast<const char*>(&marker), sizeof marker));
  ASSERT_NE(at, std::string::npos) << "the weight's bytes are not in the file as written";
  for (size_t k = 0; k < 4; ++k) bytes[at + k] = char(bytes[at + k] ^ 0x5a);
  std::ofstream(bad, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
  Marked target;
  target.weight->mutable_value().fill(-1.0f);
  try {
    load_checkpoint<float>(bad, target, nullptr, nullptr);
    FAIL() << "a checkpoint with flipped bytes loaded without a word";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(bad), std::string::npos) << msg;
    EXPECT_NE(msg.find("dataset weight fails its checksum"), std::string::npos) << msg;
  }
  // Nothing was loaded: the model is as it was.
  for (int64_t i = 0; i < target.weight->numel(); ++i) ASSERT_EQ(target.weight->value()[i], -1.0f);
}

TEST(Checkpoint, ACrashBetweenWriteAndRenameKeepsTheOldCheckpoint) {
  const std::string path = temp_path("crash_rename.h5");
  Marked old_model;
  save_checkpoint<float>(path, old_model, nullptr, {1, {}, "{}"});
  EXPECT_EXIT(
      {
        detail::set_before_rename_hook([](const std::string&, const std::string&) { std::_Exit(9); });
        Marked changed;
        changed.weight->mutable_value().fill(7.0f);
        save_checkpoint<float>(path, changed, nullptr, {2, {}, "{}"});
      },
      ::testing::ExitedWithCode(9), "");
  Marked loaded;
  CheckpointMeta meta;
  load_checkpoint<float>(path, loaded, nullptr, &meta);
  EXPECT_EQ(meta.step, 1);
  EXPECT_EQ(loaded.weight->value()[500], 1000.0f + 500 * 0.125f);
}

TEST(Checkpoint, PartialLoadWithOptimizerSkipsWhatDoesNotFit) {
  TinyModel small(8);
  Adam<float> small_opt(small.named_parameters(), AdamOptions(1e-3));
  Rng rng(3);
  train(small, small_opt, rng, 0, 2);
  const std::string path = temp_path("partial_opt.h5");
  save_checkpoint(path, small, &small_opt, {});
  TinyModel wide(16);
  Adam<float> wide_opt(wide.named_parameters(), AdamOptions(1e-3));
  const std::vector<float> before = flat_params(wide);
  EXPECT_THROW(load_checkpoint(path, wide, &wide_opt, nullptr, true), Error);
  EXPECT_EQ(flat_params(wide), before) << "a failed strict load must leave the model untouched";
  CheckpointLoadReport report;
  ASSERT_NO_THROW(report = load_checkpoint(path, wide, &wide_opt, nullptr, false));
  EXPECT_FALSE(report.optimizer_skipped.empty());
  EXPECT_NE(report.summary().find("optimizer state skipped"), std::string::npos);
  SGD<float> sgd(wide.named_parameters(), SGDOptions(0.1));
  const CheckpointLoadReport other = load_checkpoint(path, wide, &sgd, nullptr, false);
  EXPECT_FALSE(other.optimizer_loaded);
  EXPECT_NE(other.summary().find("not 'sgd'"), std::string::npos) << other.summary();
}

TEST(Optim, StepDecayScheduleWithWarmup) {
  StepDecaySchedule s;
  s.base_lr = 1e-3;
  s.total_steps = 100;
  s.warmup_steps = 4;
  EXPECT_DOUBLE_EQ(s.lr(0), 0.25e-3);
  EXPECT_DOUBLE_EQ(s.lr(3), 1e-3);
  EXPECT_DOUBLE_EQ(s.lr(69), 1e-3);
  EXPECT_DOUBLE_EQ(s.lr(70), 1e-4);
  EXPECT_NEAR(s.lr(90), 1e-5, 1e-18);
  EXPECT_NEAR(s.lr(99), 1e-5, 1e-18);
}

// set_lr_scale: a module's parameters step at a fraction of the rate (PyTorch's parameter groups),
// exactly as an optimizer of that rate would move them; a name that only starts like the module is
// not under it; scale 0 leaves its parameters where they are; 1 gives back the common rate.
TEST(Optim, AModulesRateScaleIsAParameterGroupsRate) {
  auto param = [](std::vector<float> v) {
    Tensor<float> t = Tensor<float>::zeros({int64_t(v.size())});
    for (size_t i = 0; i < v.size(); ++i) t[int64_t(i)] = v[i];
    return Var<float>::parameter(t);
  };
  Var<float> a = param({0.5f, -1.f, 2.f}), ab = param({1.f, 3.f}), bw = param({-2.f, 0.25f});
  Var<float> a_ref = param({0.5f, -1.f, 2.f}), ab_ref = param({1.f, 3.f});
  Adam<float> opt({{"a", &a}, {"ab", &ab}, {"b.w", &bw}}, AdamOptions(1e-2));
  Adam<float> quarter({{"a", &a_ref}}, AdamOptions(1e-2 * 0.25)), full({{"ab", &ab_ref}}, AdamOptions(1e-2));
  EXPECT_EQ(opt.set_lr_scale("a", 0.25), 1u);  // not "ab"
  EXPECT_EQ(opt.set_lr_scale("b", 0), 1u);
  EXPECT_EQ(opt.set_lr_scale("c", 0.5), 0u);
  EXPECT_THROW(opt.set_lr_scale("a", -1), Error);
  for (int step = 0; step < 3; ++step) {
    for (Var<float>* p : {&a, &ab, &bw, &a_ref, &ab_ref}) {
      Tensor<float> g = p->value().clone();
      g.array() = g.array() * 0.5f + float(step) * 0.1f;  // some gradient that changes with the step
      p->set_grad(g);
    }
    opt.step(), quarter.step(), full.step();
  }
  for (int64_t i = 0; i < 3; ++i) EXPECT_EQ(a.value()[i], a_ref.value()[i]);
  for (int64_t i = 0; i < 2; ++i) EXPECT_EQ(ab.value()[i], ab_ref.value()[i]);
  EXPECT_EQ(bw.value()[0], -2.f);
  EXPECT_EQ(bw.value()[1], 0.25f);
  EXPECT_DOUBLE_EQ(opt.lr_of(0), 1e-2 * 0.25);
  opt.set_lr_scale("a", 1);
  EXPECT_EQ(opt.lr_of(0), opt.lr());
  // SGD with momentum alike: a half rate on "a" is SGD at half the rate.
  Var<float> s = param({0.5f, -1.f, 2.f}), s_ref = param({0.5f, -1.f, 2.f});
  SGD<float> sgd({{"a", &s}}, SGDOptions(0.1).momentum(0.9)), half({{"a", &s_ref}}, SGDOptions(0.1 * 0.5).momentum(0.9));
  EXPECT_EQ(sgd.set_lr_scale("a", 0.5), 1u);
  for (int step = 0; step < 3; ++step) {
    for (Var<float>* p : {&s, &s_ref}) p->set_grad(p->value().clone());
    sgd.step(), half.step();
  }
  for (int64_t i = 0; i < 3; ++i) EXPECT_EQ(s.value()[i], s_ref.value()[i]);
}

TEST(Optim, StateIsCheckedAndNamesMustBeUnique) {
  Var<float> a = Var<float>::parameter(Tensor<float>::zeros({3})), b = Var<float>::parameter(Tensor<float>::zeros({2}));
  EXPECT_THROW(Adam<float>({{"w", &a}, {"w", &b}}, AdamOptions()), Error);
  Adam<float> opt({{"a", &a}, {"b", &b}}, AdamOptions());
  EXPECT_THROW(opt.load_state("exp_avg/a", Tensor<float>::zeros({})), Error);  // only "step" is a scalar
  EXPECT_THROW(opt.load_state("exp_avg/c", Tensor<float>::zeros({3})), Error);
  EXPECT_THROW(opt.load_state("nokind", Tensor<float>::zeros({3})), Error);
  EXPECT_NO_THROW(opt.load_state("step/a", Tensor<float>::zeros({})));
  EXPECT_NO_THROW(opt.load_state("exp_avg/b", Tensor<float>::zeros({2})));
}

TEST(Determinism, SameSeedSameParameters) {
  std::vector<float> runs[2];
  for (auto& run : runs) {
    TinyModel model;
    Adam<float> opt(model.named_parameters(), AdamOptions(5e-3));
    Rng rng(11);
    train(model, opt, rng, 0, 100);
    run = flat_params(model);
  }
  EXPECT_EQ(runs[0], runs[1]);  // bit-identical
}

TEST(Determinism, SaveLoadContinueEqualsUninterrupted) {
  TinyModel straight;
  Adam<float> straight_opt(straight.named_parameters(), AdamOptions(5e-3));
  Rng straight_rng(12);
  train(straight, straight_opt, straight_rng, 0, 60);

  const std::string path = temp_path("resume.h5");
  {
    TinyModel first;
    Adam<float> opt(first.named_parameters(), AdamOptions(5e-3));
    Rng rng(12);
    train(first, opt, rng, 0, 30);
    save_checkpoint(path, first, &opt, {30, rng.state(), "{}"});
  }
  TinyModel resumed(8, 1234);  // a different initialisation, overwritten by the checkpoint
  Adam<float> opt(resumed.named_parameters(), AdamOptions(5e-3));
  CheckpointMeta meta;
  load_checkpoint(path, resumed, &opt, &meta);
  Rng rng(0);
  rng.set_state(meta.rng_state);
  train(resumed, opt, rng, meta.step, 30);
  EXPECT_EQ(flat_params(resumed), flat_params(straight));
}
