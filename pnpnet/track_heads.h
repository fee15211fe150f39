// PnPNet's tracking and forecasting heads (Section 3.2-3.3, ../shared/docs/pnpnet-spec.md items
// 4-9), the learnable parts the online loop calls:
//   object feature      f = MLP_merge([bilinear(F_bev, (u, v)), f_velocity])          [K, F]
//                       f_velocity = (object vx, vy, ego vx, vy, cos w, sin w): the object's
//                       velocity by finite differences of its positions (0 for a newborn), the
//                       ego's velocity and its yaw rate w (rad/s) as (cos, sin);
//   trajectory feature  h = LSTM over a track's object features of its last T frames     [M, H]
//                       (ragged lengths, batched over tracks: the state after the last step);
//   pair affinity       C[i, j] = MLP_pair([f_i, h_j, d_ij])                              [N, M]
//                       d_ij: the displacement of detection i from track j's last position
//                       (decision: BEV features are translation invariant, so the pair score
//                       also sees how far apart they are);
//   newborn affinity    C[i, M + i] = MLP_unary(f_i)                                      [N]
//   refinement          MLP_refine(h) -> a score and (du, dv) for the last T0 waypoints   [M], [M, T0, 2]
//   forecast            MLP_predict(h) -> (du, dv) of the next waypoints from the last    [M, W, 2]
//                       (the online loop adds them to constant velocity: Note [Forecast on velocity])
// Every MLP has ReLU between its layers and a linear output. Positions are metres in the frame's
// ego plane; sample_bev maps them onto the feature map's cells (detection.h's grid).
#pragma once

#include <memory>
#include <vector>

#include "layers/linear.h"
#include "layers/lstm.h"
#include "pnpnet/detection.h"

namespace pnp {

struct TrackHeadsConfig {
  int64_t bev_channels = 128;                    // the backbone's output_channels (derived, not a key)
  int64_t object_feature = 64;                   // F (decision: the paper gives no widths)
  std::vector<int64_t> merge_hidden = {128};     // MLP_merge's hidden widths
  int64_t trajectory_feature = 128;              // H, the LSTM's hidden size
  std::vector<int64_t> pair_hidden = {128, 64};  // MLP_pair
  std::vector<int64_t> unary_hidden = {64};      // MLP_unary
  std::vector<int64_t> refine_hidden = {128};    // MLP_refine
  std::vector<int64_t> predict_hidden = {128};   // MLP_predict
  int64_t refine_waypoints = 4;                  // T0 [4]
  int64_t forecast_waypoints = 6;                // [3 s at 0.5 s]
  // MLP_refine's and MLP_predict's output layers start at zero (decision, measured): a new model
  // neither moves a detection nor adds to the forecast's constant velocity (none with
  // tracking.forecast_velocity_frames 0), so the refinement starts from the detector's boxes
  // instead of random offsets of ~0.5 m; Adam moves the output layer from the first step.
  bool zero_init_outputs = true;
  bool motion_feature = true;  // f_velocity enters MLP_merge (derived from tracking.motion_feature, not a key)
  void validate() const;       // throws naming the key (tracking.*)
};

constexpr int64_t kVelocityFeatures = 6;  // object vx, vy, ego vx, vy, cos w, sin w

template <class T>
struct Refinement {
  Var<T> score;    // [M] the track's new score (logit)
  Var<T> offsets;  // [M, T0, 2] (du, dv) of its last T0 waypoints, metres
};

template <class T>
class TrackHeads : public Module<T> {
 public:
  TrackHeads(const TrackHeadsConfig& config, Rng& rng);
  // bev [K, C] sampled features, velocity [K, 6] -> [K, F] (the velocity may carry gradient: it
  // is a finite difference of refined positions; without motion_feature MLP_merge reads bev alone).
  Var<T> object_features(const Var<T>& bev, const Var<T>& velocity);
  // sequences [M, T, F] (ragged: lengths [M], 1 <= length <= T) -> [M, H].
  Var<T> trajectory_features(const Var<T>& sequences, const IndexTensor& lengths);
  // f [N, F], h [M, H], displacement [N, M, 2] -> [N, M].
  Var<T> pair_affinity(const Var<T>& f, const Var<T>& h, const Tensor<T>& displacement);
  // Chosen pairs: MLP_pair([f[rows[p]], h[cols[p]], displacement[p]]) -> [P]; displacement [P, 2].
  Var<T> pair_scores(const Var<T>& f, const Var<T>& h, const IndexTensor& rows, const IndexTensor& cols, const Var<T>& displacement);
  Var<T> newborn_affinity(const Var<T>& f);  // [N, F] -> [N]
  Refinement<T> refine(const Var<T>& h);     // [M, H]
  Var<T> forecast(const Var<T>& h);          // [M, H] -> [M, W, 2]
  const TrackHeadsConfig& config() const { return config_; }

 private:
  TrackHeadsConfig config_;
  std::shared_ptr<MLP<T>> merge_, pair_, unary_, refine_, predict_;
  std::shared_ptr<LSTM<T>> lstm_;
};

// The features of a BEV map at points of the frame's ego plane: map [1, H, W, C] (the backbone's
// F_bev on `grid`, channels-last as the backbone gives it), xy [K, 2] metres -> [K, C], bilinear, 0 outside the map. The points may carry
// gradient (refined positions).
template <class T>
Var<T> sample_bev(const Var<T>& map, const DetectionGrid& grid, const Var<T>& xy);

}  // namespace pnp
