// The w/o-track baseline's forecast targets and loss; see forecast_targets.h.
#include "train/forecast_targets.h"

#include "autograd/error.h"
#include "autograd/ops/index_ops.h"
#include "autograd/ops/loss.h"
#include "autograd/ops/shape_ops.h"

namespace pnp {

ForecastTargets make_forecast_targets(const DetectionTargets& detection, const std::vector<BoxLabel>& labels, int64_t waypoints) {
  ForecastTargets t;
  t.classes = detection.classes, t.rows = detection.rows, t.columns = detection.columns, t.waypoints = waypoints;
  const int64_t pixels = t.rows * t.columns;
  for (int64_t c = 0; c < t.classes; ++c)
    for (int64_t cell = 0; cell < pixels; ++cell) {
      const int32_t box = detection.box[size_t(c * pixels + cell)];
      if (detection.label[size_t(c * pixels + cell)] != 1 || box < 0) continue;
      const BoxLabel& b = labels[size_t(box)];
      for (int64_t k = 0; k < waypoints && k < int64_t(b.future.size()); ++k) {
        if (!b.future_valid[size_t(k)]) continue;  // not annotated that far ahead: masked
        const int64_t channel = 2 * (c * waypoints + k);
        t.index.push_back(channel * pixels + cell), t.offset.push_back(b.future[size_t(k)][0] - b.x);
        t.index.push_back((channel + 1) * pixels + cell), t.offset.push_back(b.future[size_t(k)][1] - b.y);
      }
    }
  return t;
}

template <class T>
Var<T> forecast_loss(const Var<T>& forecast, const ForecastTargets& t) {
  PNP_CHECK(forecast.shape() == (Shape{1, 2 * t.waypoints * t.classes, t.rows, t.columns}), "forecast_loss: forecast ",
            shape_str(forecast.shape()), " does not match the targets (", t.classes, " classes, ", t.waypoints, " waypoints on ", t.rows,
            " x ", t.columns, ")");
  if (t.index.empty()) return Var<T>(Tensor<T>::scalar(T(0)));
  const int64_t n = int64_t(t.index.size());
  const Var<T> chosen = index_select(reshape(forecast, {forecast.value().numel()}), 0, IndexTensor::from_data({n}, t.index));  // [n]
  const std::vector<T> target(t.offset.begin(), t.offset.end());
  return smooth_l1(chosen, Tensor<T>::from_data({n}, target));
}

template Var<float> forecast_loss(const Var<float>&, const ForecastTargets&);
template Var<double> forecast_loss(const Var<double>&, const ForecastTargets&);

}  // namespace pnp
