// A whole online frame of PnPNet (detect + track + forecast, no gradient: OnlinePnPNet::step, as
// pnp_track and pnp_eval run it) at the two configs of bench_configs.h, and what a training frame
// of the detector keeps on the tape for backward.
//
// BM_OnlineFrame: random weights with every cell's score logit raised, so each frame brings the
// full N = 50 detections after NMS and the tracker holds its M = 50 tracks of up to T = 16
// frames: the loop's worst case. The ego stands still; a scene is 40 frames at 10 Hz. With
// PNP_BENCH_PROFILE=1 in the environment it prints the profiler's table of its frames after the
// run (autograd/profiler.h), as pnp_eval --profile does.
//
// BM_TrainingFrameTape: one frame's detector forward (backbone + header) with gradient, as a
// training clip's frame with its backbone on the tape; counters: tape_MB, the bytes it leaves
// allocated for backward (the caching allocator's bytes in use after the forward, less before),
// and peak_MB, the allocator's peak above the start through forward and backward.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "autograd/autograd.h"
#include "bench/bench_configs.h"
#include "pnpnet/online_tracker.h"
#include "pnpnet/pnpnet.h"

using namespace pnp;

namespace {

void raise_scores(PnPNet<float>& model, int64_t classes) {
  for (auto& [name, p] : model.named_parameters())
    if (name == "header.output.bias")
      for (int64_t c = 0; c < classes; ++c) p->mutable_value().data()[c * (kBoxParams + 1) + kBoxParams] = 4.0f;
}

void BM_OnlineFrame(benchmark::State& state) {
  const bench::BenchConfig& b = bench::bench_config(int(state.range(0)));
  const RunConfig& rc = b.rc;
  Rng rng(1);
  PnPNet<float> model(rc.backbone(), rc.header(), rc.tracker_config(), rng);
  raise_scores(model, int64_t(rc.model.classes.size()));
  OnlinePnPNet<float> online(model, rc.detection_grid(), rc.decode, rc.predict.step_s);
  int64_t frame = 0, tracks = 0;
  const char* profile = std::getenv("PNP_BENCH_PROFILE");
  Profiler::set_enabled(profile && std::string(profile) == "1");
  for (auto _ : state) {
    if (frame % 40 == 0) online.reset();
    TrackerFrame info;
    info.timestamp_us = frame * 100000;
    info.dt_s = frame % 40 == 0 ? 0.0 : 0.1;
    tracks += int64_t(online.step(b.voxels, info).size());
    ++frame;
  }
  state.counters["tracks"] = double(tracks) / double(std::max<int64_t>(frame, 1));
  if (Profiler::enabled()) {
    std::fprintf(stderr, "BM_OnlineFrame/%lld: %lld frames\n%s", static_cast<long long>(state.range(0)), static_cast<long long>(frame),
                 Profiler::table().c_str());
    Profiler::set_enabled(false);
  }
}
BENCHMARK(BM_OnlineFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_TrainingFrameTape(benchmark::State& state) {
  const bench::BenchConfig& b = bench::bench_config(int(state.range(0)));
  const RunConfig& rc = b.rc;
  Rng rng(1);
  Detector<float> model(rc.backbone(), rc.header(), rng);
  CachingAllocator& allocator = CachingAllocator::instance();
  double tape_mb = 0, peak_mb = 0;
  for (auto _ : state) {
    const int64_t before = allocator.stats().bytes_in_use;
    allocator.reset_peak();
    {
      const Var<float> out = model.forward(b.voxels);  // [1, 7 C, H/4, W/4]
      const Var<float> loss = sum(out);
      tape_mb = double(allocator.stats().bytes_in_use - before) / 1e6;
      loss.backward();
    }
    peak_mb = double(allocator.stats().peak_bytes_in_use - before) / 1e6;
    model.zero_grad();
  }
  state.counters["tape_MB"] = tape_mb;
  state.counters["peak_MB"] = peak_mb;
}
BENCHMARK(BM_TrainingFrameTape)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
