// The w/o-track baseline's model and decoding; see wo_track.h.
#include "pnpnet/wo_track.h"

#include "autograd/error.h"

namespace pnp {

template <class T>
WoTrackNet<T>::WoTrackNet(const BackboneConfig& backbone, const HeaderConfig& header, const HeaderConfig& forecast_header,
                          int64_t waypoints, Rng& rng)
    : Detector<T>(backbone, header, rng), waypoints_(waypoints) {
  PNP_CHECK(waypoints >= 1, "WoTrackNet: the forecast needs at least one waypoint ('predict.horizon_s' / 'predict.step_s')");
  HeaderConfig f = forecast_header;
  f.classes = header.classes;
  forecast_ = this->register_module("forecast", std::make_shared<DetectionHeader<T>>(backbone.output_channels, f, rng, 2 * waypoints));
  for (auto& [name, p] : forecast_->named_parameters())
    if (name.rfind("output.", 0) == 0) p->mutable_value().fill(T(0));  // "stays put" (wo_track.h)
}

template <class T>
WoTrackOutput<T> WoTrackNet<T>::forward_with_forecast(const OccupiedVoxels& voxels) {
  const Var<T> features = this->backbone().forward_nhwc(voxels);  // [1, H, W, C_bev]
  return {this->header().forward_nhwc(features), forecast_->forward_nhwc(features)};
}

template <class T>
std::vector<std::array<double, 2>> decode_forecast(const Tensor<T>& forecast, const Detection& d, int64_t waypoints) {
  PNP_CHECK(forecast.dim() == 4 && forecast.size(1) >= 2 * waypoints * (d.class_index + 1), "decode_forecast: forecast ",
            shape_str(forecast.shape()), " has no waypoints of class ", d.class_index);
  std::vector<std::array<double, 2>> out;
  for (int64_t k = 0; k < waypoints; ++k) {
    const int64_t channel = 2 * (int64_t(d.class_index) * waypoints + k);
    out.push_back(
        {d.box.x + double(forecast.at({0, channel, d.row, d.column})), d.box.y + double(forecast.at({0, channel + 1, d.row, d.column}))});
  }
  return out;
}

template class WoTrackNet<float>;
template class WoTrackNet<double>;
template std::vector<std::array<double, 2>> decode_forecast(const Tensor<float>&, const Detection&, int64_t);
template std::vector<std::array<double, 2>> decode_forecast(const Tensor<double>&, const Detection&, int64_t);

}  // namespace pnp
