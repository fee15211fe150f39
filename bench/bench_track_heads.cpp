// PnPNet's tracking heads for one frame at the default widths (F = 64, H = 128) on a 64-channel
// 100 x 100 BEV map: object features of 50 detections and of 50 tracks x T = 16 waypoints (one
// sampling call and one MLP_merge call each), the LSTM over the tracks, the 50 x 50 pair
// affinities, the newborn scores, refinement and forecasts; forward + backward of their sum, float.
// scripts/bench_vs_torch.py runs the same shapes in PyTorch.
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"
#include "pnpnet/track_heads.h"

using namespace pnp;

static void BM_TrackHeadsFrame(benchmark::State& state) {
  Rng rng(3);
  TrackHeadsConfig c;
  c.bev_channels = 64;
  TrackHeads<float> heads(c, rng);
  DetectionGrid g;
  g.x_min = -50, g.y_min = -50, g.cell_x = 1, g.cell_y = 1, g.rows = 100, g.columns = 100;
  Var<float> map = Var<float>::parameter(Tensor<float>::normal({1, 100, 100, 64}, rng));  // [1, H, W, C]
  const Var<float> det_xy(Tensor<float>::uniform({50, 2}, rng, -45, 45));                 // [N, 2]
  const Var<float> way_xy(Tensor<float>::uniform({800, 2}, rng, -45, 45));                // [M T, 2]
  const Var<float> det_velocity(Tensor<float>::normal({50, kVelocityFeatures}, rng));     // [N, 6]
  const Var<float> way_velocity(Tensor<float>::normal({800, kVelocityFeatures}, rng));    // [M T, 6]
  const Tensor<float> displacement = Tensor<float>::normal({50, 50, 2}, rng);             // [N, M, 2]
  const IndexTensor lengths = IndexTensor::full({50}, 16);
  for (auto _ : state) {
    const Var<float> f = heads.object_features(sample_bev(map, g, det_xy), det_velocity);                                 // [50, F]
    const Var<float> waypoints = reshape(heads.object_features(sample_bev(map, g, way_xy), way_velocity), {50, 16, 64});  // [50, 16, F]
    const Var<float> h = heads.trajectory_features(waypoints, lengths);                                                   // [50, H]
    const Refinement<float> r = heads.refine(h);
    const Var<float> total = sum(heads.pair_affinity(f, h, displacement)) + sum(heads.newborn_affinity(f)) + sum(r.score) + sum(r.offsets) +
                             sum(heads.forecast(h));
    total.backward();
    heads.zero_grad();
    map.zero_grad();
  }
}
BENCHMARK(BM_TrackHeadsFrame)->Unit(benchmark::kMillisecond)->UseRealTime();
