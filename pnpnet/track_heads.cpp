// The tracking and forecasting heads; see track_heads.h.
#include "pnpnet/track_heads.h"

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/index_ops.h"
#include "autograd/ops/sample.h"
#include "autograd/ops/shape_ops.h"

namespace pnp {

namespace {

std::vector<int64_t> widths(int64_t in, const std::vector<int64_t>& hidden, int64_t out) {
  std::vector<int64_t> w{in};
  w.insert(w.end(), hidden.begin(), hidden.end());
  w.push_back(out);
  return w;
}

}  // namespace

void TrackHeadsConfig::validate() const {
  PNP_CHECK(bev_channels > 0, "tracking: the BEV feature map needs channels");
  PNP_CHECK(object_feature > 0 && trajectory_feature > 0,
            "'tracking.heads.object_feature' and 'tracking.heads.trajectory_feature' must be > 0");
  PNP_CHECK(refine_waypoints >= 1 && forecast_waypoints >= 1,
            "'tracking.heads.refine_waypoints' must be >= 1 and 'predict.horizon_s' / 'predict.step_s' give >= 1 forecast waypoint");
  for (const auto* hidden : {&merge_hidden, &pair_hidden, &unary_hidden, &refine_hidden, &predict_hidden})
    for (int64_t w : *hidden) PNP_CHECK(w > 0, "'tracking.heads': every hidden width must be > 0, got ", w);
}

template <class T>
TrackHeads<T>::TrackHeads(const TrackHeadsConfig& c, Rng& rng) : config_(c) {
  c.validate();
  const int64_t F = c.object_feature, H = c.trajectory_feature;
  merge_ = this->register_module(
      "merge",
      std::make_shared<MLP<T>>(MLPOptions(widths(c.bev_channels + (c.motion_feature ? kVelocityFeatures : 0), c.merge_hidden, F)), &rng));
  lstm_ = this->register_module("lstm", std::make_shared<LSTM<T>>(LSTMOptions(F, H), &rng));
  pair_ = this->register_module("pair", std::make_shared<MLP<T>>(MLPOptions(widths(F + H + 2, c.pair_hidden, 1)), &rng));
  unary_ = this->register_module("unary", std::make_shared<MLP<T>>(MLPOptions(widths(F, c.unary_hidden, 1)), &rng));
  refine_ =
      this->register_module("refine", std::make_shared<MLP<T>>(MLPOptions(widths(H, c.refine_hidden, 1 + 2 * c.refine_waypoints)), &rng));
  predict_ =
      this->register_module("predict", std::make_shared<MLP<T>>(MLPOptions(widths(H, c.predict_hidden, 2 * c.forecast_waypoints)), &rng));
  if (c.zero_init_outputs) {
    const std::string refine_out = "fc" + std::to_string(c.refine_hidden.size()) + ".";
    const std::string predict_out = "fc" + std::to_string(c.predict_hidden.size()) + ".";
    for (auto& [name, p] : refine_->named_parameters())
      if (name.rfind(refine_out, 0) == 0) p->mutable_value().fill(T(0));
    for (auto& [name, p] : predict_->named_parameters())
      if (name.rfind(predict_out, 0) == 0) p->mutable_value().fill(T(0));
  }
}

template <class T>
Var<T> TrackHeads<T>::object_features(const Var<T>& bev, const Var<T>& velocity) {
  PNP_CHECK(bev.dim() == 2 && bev.size(1) == config_.bev_channels, "object_features: bev must be [K, ", config_.bev_channels, "], got ",
            shape_str(bev.shape()));
  PNP_CHECK(velocity.shape() == (Shape{bev.size(0), kVelocityFeatures}), "object_features: velocity must be [", bev.size(0), ", ",
            kVelocityFeatures, "], got ", shape_str(velocity.shape()));
  return config_.motion_feature ? merge_->forward(concat<T>({bev, velocity}, 1)) : merge_->forward(bev);  // [K, F]
}

template <class T>
Var<T> TrackHeads<T>::trajectory_features(const Var<T>& sequences, const IndexTensor& lengths) {
  PNP_CHECK(sequences.dim() == 3 && sequences.size(2) == config_.object_feature, "trajectory_features: sequences must be [M, T, ",
            config_.object_feature, "], got ", shape_str(sequences.shape()));
  return lstm_->forward(sequences, lengths).last_h;  // [M, H]
}

template <class T>
Var<T> TrackHeads<T>::pair_affinity(const Var<T>& f, const Var<T>& h, const Tensor<T>& displacement) {
  const int64_t N = f.size(0), M = h.size(0);
  PNP_CHECK(displacement.shape() == (Shape{N, M, 2}), "pair_affinity: displacement must be [", N, ", ", M, ", 2], got ",
            shape_str(displacement.shape()));
  std::vector<int64_t> rows, cols;
  for (int64_t i = 0; i < N; ++i)
    for (int64_t j = 0; j < M; ++j) rows.push_back(i), cols.push_back(j);
  const Var<T> pairs = pair_scores(f, h, IndexTensor::from_data({N * M}, rows), IndexTensor::from_data({N * M}, cols),
                                   Var<T>(displacement.reshape({N * M, 2})));
  return reshape(pairs, {N, M});
}

template <class T>
Var<T> TrackHeads<T>::pair_scores(const Var<T>& f, const Var<T>& h, const IndexTensor& rows, const IndexTensor& cols,
                                  const Var<T>& displacement) {
  const int64_t P = rows.numel();
  PNP_CHECK(cols.numel() == P && displacement.shape() == (Shape{P, 2}), "pair_scores: ", P, " rows, ", cols.numel(),
            " columns and displacement ", shape_str(displacement.shape()), " do not agree");
  if (P == 0) return Var<T>(Tensor<T>::zeros({0}));
  const Var<T> fi = index_select(f, 0, rows);                 // [P, F]
  const Var<T> hj = index_select(h, 0, cols);                 // [P, H]
  const Var<T> pairs = concat<T>({fi, hj, displacement}, 1);  // [P, F + H + 2]
  return reshape(pair_->forward(pairs), {P});
}

template <class T>
Var<T> TrackHeads<T>::newborn_affinity(const Var<T>& f) {
  return reshape(unary_->forward(f), {f.size(0)});  // [N]
}

template <class T>
Refinement<T> TrackHeads<T>::refine(const Var<T>& h) {
  const int64_t M = h.size(0), T0 = config_.refine_waypoints;
  const Var<T> out = refine_->forward(h);  // [M, 1 + 2 T0]
  return {reshape(slice(out, 1, 0, 1), {M}), reshape(slice(out, 1, 1, 1 + 2 * T0), {M, T0, 2})};
}

template <class T>
Var<T> TrackHeads<T>::forecast(const Var<T>& h) {
  return reshape(predict_->forward(h), {h.size(0), config_.forecast_waypoints, 2});  // [M, W, 2]
}

template <class T>
Var<T> sample_bev(const Var<T>& map, const DetectionGrid& grid, const Var<T>& xy) {
  PNP_CHECK(map.dim() == 4 && map.size(0) == 1 && map.size(1) == grid.rows && map.size(2) == grid.columns, "sample_bev: map ",
            shape_str(map.shape()), " is not [1, ", grid.rows, ", ", grid.columns, ", C] (channels-last)");
  PNP_CHECK(xy.dim() == 2 && xy.size(1) == 2, "sample_bev: points must be [K, 2], got ", shape_str(xy.shape()));
  // Cell (row, col) has its centre at x = x_min + (col + 0.5) cell_x: u = (x - x_min) / cell_x - 0.5.
  const Tensor<T> origin = Tensor<T>::from_data({1, 2}, {T(grid.x_min + 0.5 * grid.cell_x), T(grid.y_min + 0.5 * grid.cell_y)});
  const Tensor<T> scale = Tensor<T>::from_data({1, 2}, {T(1 / grid.cell_x), T(1 / grid.cell_y)});
  const Var<T> uv = (xy - Var<T>(origin)) * Var<T>(scale);  // [K, 2] (column, row)
  return bilinear_sample_nhwc(reshape(map, {grid.rows, grid.columns, map.size(3)}), uv);
}

template class TrackHeads<float>;
template class TrackHeads<double>;
template Var<float> sample_bev(const Var<float>&, const DetectionGrid&, const Var<float>&);
template Var<double> sample_bev(const Var<double>&, const DetectionGrid&, const Var<double>&);

}  // namespace pnp
