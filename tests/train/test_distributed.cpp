// pnp_train under mpirun (train/distributed.h): two and four processes give the parameters and the
// logged losses of one process bit for bit (PnPNet's detector phase and its clips, B = 4 clips a
// step; buckets of every size down to one float; B = 6 on three ranks, whose shares are not all
// nodes of the tree);
// a rank that hangs stops the job within the timeout with a message naming it, the checkpoint
// before stays good and a resume, at another process count, ends on the weights of the
// uninterrupted run; a rank that dies stops the job, and the run resumes. Runs the built pnp_train through
// mpirun: skipped, saying why, where the build has no MPI or mpirun is missing. Labelled slow.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "data/synth/dataset_writer.h"
#include "layers/checkpoint.h"
#include "pnpnet/pnpnet.h"
#include "train/config.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

const std::string root = (fs::temp_directory_path() / ("pnp_distributed_test_" + std::to_string(::getpid()))).string();
struct RemoveAtExit {
  ~RemoveAtExit() { fs::remove_all(root); }
} remove_at_exit;
const std::string pnp_train = std::string(PNP_BIN_DIR) + "/pnp_train";

struct Command {
  int exit_code = -1;
  double seconds = 0;
  std::string output;
};

// Runs a shell command with one OpenMP thread a process, capturing its output.
Command shell(const std::string& command) {
  const std::string log = root + "/command.log";
  const std::string full =
      "OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
      "OMPI_MCA_btl_vader_single_copy_mechanism=none " +
      command + " >" + log + " 2>&1";
  const auto start = std::chrono::steady_clock::now();
  const int status = std::system(full.c_str());
  Command r;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  std::stringstream text;
  text << std::ifstream(log).rdbuf();
  r.output = text.str();
  return r;
}

std::string mpirun(int processes) {
  return "mpirun --oversubscribe --bind-to none -x OMP_NUM_THREADS -np " + std::to_string(processes) + " ";
}

// Why these tests cannot run here, or "".
std::string write_config(const std::string& name, double timeout_s = 600, int64_t batch = 4, int64_t bucket_floats = 1 << 20);

std::string missing() {
#ifndef PNP_HAVE_MPI
  return "this build has no MPI (install libopenmpi-dev and configure with -DPNP_MPI=ON)";
#else
  if (std::system("command -v mpirun >/dev/null 2>&1") != 0) return "mpirun is not on PATH (apt-get install openmpi-bin)";
  // This machine's MPI must start two processes of pnp_train (each joins the world and leaves it).
  static const Command probe = shell(mpirun(2) + pnp_train + " --print-config --config " + write_config("probe"));
  if (probe.exit_code != 0) return "mpirun cannot start 2 processes of pnp_train on this machine: " + probe.output;
  return "";
#endif
}

// A tiny PnPNet (its detector phase, then clips through the online loop), `batch` clips a step.
std::string write_config(const std::string& name, double timeout_s, int64_t batch, int64_t bucket_floats) {
  static const bool world_written = [] {
    fs::create_directories(root);
    synth::SynthOptions o;
    o.out = root + "/data", o.scenes = 2, o.seed = 1, o.scene_seconds = 3, o.quiet = true;
    synth::write_synthetic_dataset(o);
    return true;
  }();
  (void)world_written;
  Json c = Json::parse(R"({
    "data": {"version": "v1.0-synth", "train_split": "synth_train", "val_split": "synth_val", "synth_scenes": 0, "sweeps": 2},
    "voxels": {"x_range": [-16.0, 16.0], "y_range": [-16.0, 16.0], "z_range": [-3.0, 5.0], "size": [0.5, 0.5, 1.0]},
    "model": {"backbone": {"stem_channels": [8, 8], "scale_channels": [16, 16, 16], "cross_scale_modules": 1, "output_channels": 16,
                           "norm_groups": 4},
              "header": {"layers": 1, "channels": 16, "norm_groups": 4}},
    "tracking": {"track_length": 3, "feature_memory": 3, "heads": {"object_feature": 8, "merge_hidden": [8], "trajectory_feature": 8,
                 "pair_hidden": [8], "unary_hidden": [8], "refine_hidden": [8], "predict_hidden": [8], "refine_waypoints": 2}},
    "train": {"detector_steps": 3, "steps": 3, "clip_length": 4, "memory_frames": 1, "batch_clips": 4, "log_every": 1,
              "checkpoint_every": 2, "warmup_steps": 2}
  })");
  c["data"]["dataroot"] = root + "/data";
  c["train"]["collective_timeout_s"] = timeout_s, c["train"]["batch_clips"] = batch, c["train"]["exchange_bucket_floats"] = bucket_floats;
  const std::string path = root + "/" + name + ".json";
  std::ofstream(path) << c.dump(2);
  return path;
}

// The run's log lines without the timings.
std::vector<Json> log_of(const std::string& run) {
  std::vector<Json> lines;
  std::ifstream in(run + "/metrics.jsonl");
  for (std::string line; std::getline(in, line);) {
    Json j = Json::parse(line);
    j.erase("steps_per_s"), j.erase("loader_wait_s"), j.erase("exchange_s");
    lines.push_back(j);
  }
  return lines;
}

// Every parameter of a checkpoint, by name, as bits.
std::vector<std::pair<std::string, std::vector<uint32_t>>> weights_of(const std::string& config, const std::string& checkpoint) {
  const RunConfig rc = run_config(load_config(config), config);
  Rng rng(11);
  PnPNet<float> model(rc.backbone(), rc.header(), rc.tracker_config(), rng);
  load_checkpoint<float>(checkpoint, model, nullptr, nullptr, true);
  std::vector<std::pair<std::string, std::vector<uint32_t>>> out;
  for (const auto& [name, p] : model.named_parameters()) {
    std::vector<uint32_t> bits;
    for (int64_t i = 0; i < p->numel(); ++i) bits.push_back(std::bit_cast<uint32_t>(p->value().data()[i]));
    out.emplace_back(name, bits);
  }
  return out;
}

const std::string final_checkpoint = "/checkpoints/step_00000006.h5";

int64_t parameter_count(const std::string& config) {
  const RunConfig rc = run_config(load_config(config), config);
  Rng rng(11);
  int64_t count = 0;
  for (const auto& [name, p] : PnPNet<float>(rc.backbone(), rc.header(), rc.tracker_config(), rng).named_parameters()) count += p->numel();
  return count;
}

// The one-process run of `batch` clips a step every other is compared with.
const std::string& reference_run(int64_t batch = 4) {
  static std::map<int64_t, std::string> runs;
  if (!runs.count(batch)) {
    const std::string clips = std::to_string(batch), out = root + "/one_b" + clips;
    const std::string config = write_config(std::string("c").append(clips), 600, batch);
    const Command r = shell(pnp_train + " --quiet --config " + config + " --out " + out);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    runs[batch] = out;
  }
  return runs[batch];
}

// Trains `config` on `processes` ranks and expects the log and the weights of the one-process run.
void expect_same_as_one_process(const std::string& config, int processes, int64_t batch, const std::string& what) {
  const std::string out = root + "/" + what;
  const Command r = shell(mpirun(processes) + pnp_train + " --quiet --config " + config + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(std::to_string(processes) + " processes"), std::string::npos) << r.output;
  EXPECT_EQ(log_of(out), log_of(reference_run(batch))) << what;
  EXPECT_EQ(weights_of(config, out + final_checkpoint), weights_of(config, reference_run(batch) + final_checkpoint)) << what;
}

}  // namespace

TEST(Distributed, TwoAndFourProcessesGiveTheWeightsAndLossesOfOneBitForBit) {
  if (const std::string why = missing(); !why.empty()) GTEST_SKIP() << why;
  const std::string config = write_config("c4");
  ASSERT_EQ(log_of(reference_run(4)).size(), 6u);
  for (int processes : {2, 4}) expect_same_as_one_process(config, processes, 4, "np" + std::to_string(processes));
  // Buckets: the last one a single float (so some ranks' shard of it is empty), and many small ones.
  const int64_t floats = parameter_count(config);
  for (int processes : {2, 4})
    expect_same_as_one_process(write_config("last_bucket_1", 600, 4, floats - 1), processes, 4,
                               "last_bucket_1_np" + std::to_string(processes));
  expect_same_as_one_process(write_config("small_buckets", 600, 4, 4099), 2, 4, "small_buckets");
  // Six clips on three ranks: shares [0, 2), [2, 4), [4, 6) are not all nodes of the tree (two frontier nodes on two ranks).
  expect_same_as_one_process(write_config("b6_small_buckets", 600, 6, 4099), 3, 6, "b6_np3");
  const Command three = shell(mpirun(3) + pnp_train + " --quiet --config " + config + " --out " + root + "/np3");
  EXPECT_NE(three.exit_code, 0);
  EXPECT_NE(three.output.find("'train.batch_clips' (4) must be a multiple of the number of processes (3"), std::string::npos)
      << three.output;
}

TEST(Distributed, AHungRankIsNamedAndTheJobStopsAndAResumeAtAnotherCountEndsOnTheSameWeights) {
  if (const std::string why = missing(); !why.empty()) GTEST_SKIP() << why;
  const std::string config = write_config("quick_timeout", 10), out = root + "/hang";
  const Command hung = shell(mpirun(2) + pnp_train + " --quiet --config " + config + " --out " + out + " --inject-fault hang:1:4");
  EXPECT_NE(hung.exit_code, 0);
  EXPECT_LT(hung.seconds, 90) << "the job should stop soon after the 10 s timeout";
  EXPECT_NE(hung.output.find("rank(s) 1 did not reach the gradient exchange of step 4 within 10 s"), std::string::npos) << hung.output;
  ASSERT_TRUE(fs::exists(out + "/checkpoints/step_00000002.h5"));
  EXPECT_FALSE(fs::exists(out + "/checkpoints/step_00000004.h5"));
  const Command resumed = shell(pnp_train + " --quiet --config " + config + " --out " + out + " --resume");  // one process now
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_EQ(log_of(out), log_of(reference_run()));
  EXPECT_EQ(weights_of(config, out + final_checkpoint), weights_of(config, reference_run() + final_checkpoint));
}

TEST(Distributed, ARankThatDiesStopsTheJobAndTheRunResumes) {
  if (const std::string why = missing(); !why.empty()) GTEST_SKIP() << why;
  const std::string config = write_config("dies", 10), out = root + "/dies";
  // Step 4: rank 0 has finished step 2's checkpoint before rank 1 can pass step 3.
  const Command died = shell(mpirun(2) + pnp_train + " --quiet --config " + config + " --out " + out + " --inject-fault exit:1:4");
  EXPECT_NE(died.exit_code, 0);
  EXPECT_LT(died.seconds, 90);
  EXPECT_NE(died.output.find("rank 1 of 2): injected fault 'exit'"), std::string::npos) << died.output;
  if (died.output.find("Process name:") != std::string::npos) {  // OpenMPI 4's mpirun names the process that died: [[job,1],rank]
    EXPECT_NE(died.output.find(",1],1]"), std::string::npos) << died.output;
  }
  ASSERT_TRUE(fs::exists(out + "/checkpoints/step_00000002.h5"));
  const Command resumed = shell(mpirun(2) + pnp_train + " --quiet --config " + config + " --out " + out + " --resume");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_EQ(weights_of(config, out + final_checkpoint), weights_of(config, reference_run() + final_checkpoint));
}
