// The paper's "PnPNet, w/o track" baseline (Section 4, after FaF): no tracking module; a conv
// forecasting header beside the detection header on the same backbone predicts, at every cell and
// for every class, where the object there will be at each of the next W waypoints:
//   forecast header  the detection header's layout (model.forecast_header: 3x3 convs, GroupNorm,
//                    ReLU), then a 1x1 conv to 2 W C channels; for class c and waypoint k,
//                    channels 2 (c W + k) and 2 (c W + k) + 1 are (dx, dy) in metres of the object's
//                    centre at +(k + 1) steps (k from 0) from its centre now, in the frame's ego coordinates.
//   decoding         a detection's forecast is its decoded centre plus the offsets at its cell.
// Decision: offsets from the object's current centre (not from the cell), so the forecast
// header learns motion alone and a detection's localisation error is not counted twice; its
// output layer starts at zero (a new model forecasts "stays put"), as the tracker's MLP_predict.
// Registered as "backbone", "header" and "forecast": a detection checkpoint loads into it as a
// partial load (train.init_from).
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "pnpnet/backbone.h"

namespace pnp {

template <class T>
struct WoTrackOutput {
  Var<T> header;    // [1, 7 C, H, W]
  Var<T> forecast;  // [1, 2 W C, H, W]
};

template <class T>
class WoTrackNet : public Detector<T> {
 public:
  // forecast_header: its layers, channels and norm groups (its classes are the header's); W waypoints.
  WoTrackNet(const BackboneConfig& backbone, const HeaderConfig& header, const HeaderConfig& forecast_header, int64_t waypoints, Rng& rng);
  WoTrackOutput<T> forward_with_forecast(const OccupiedVoxels& voxels);
  int64_t waypoints() const { return waypoints_; }

 private:
  std::shared_ptr<DetectionHeader<T>> forecast_;
  int64_t waypoints_;
};

// The W forecast centres (ego) of a decoded detection: its centre plus the offsets at its cell.
template <class T>
std::vector<std::array<double, 2>> decode_forecast(const Tensor<T>& forecast, const Detection& detection, int64_t waypoints);

}  // namespace pnp
