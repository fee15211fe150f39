// PnPNet's tracking heads: shapes, the pair affinity equal to one MLP_pair call per pair, BEV
// sampling on the detection grid's cells, and every head's gradient in double, with respect to
// its inputs and to every parameter.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "pnpnet/track_heads.h"

using namespace pnp;

namespace {

TrackHeadsConfig tiny() {
  TrackHeadsConfig c;
  c.bev_channels = 5, c.object_feature = 4, c.merge_hidden = {6}, c.trajectory_feature = 3, c.pair_hidden = {5};
  c.unary_hidden = {4}, c.refine_hidden = {4}, c.predict_hidden = {4}, c.refine_waypoints = 2, c.forecast_waypoints = 3;
  c.zero_init_outputs = false;  // random output layers: every weight's gradient is nonzero in the checks
  return c;
}

DetectionGrid small_grid() {
  DetectionGrid g;
  g.x_min = -4, g.y_min = -2, g.cell_x = 0.5, g.cell_y = 0.5, g.rows = 8, g.columns = 16;
  return g;
}

}  // namespace

TEST(TrackHeads, ShapesAndOneCallPerPair) {
  Rng rng(1);
  TrackHeads<double> heads(tiny(), rng);
  Rng data(2);
  const Var<double> bev(Tensor<double>::normal({4, 5}, data));
  const Var<double> f = heads.object_features(bev, Var<double>(Tensor<double>::normal({4, kVelocityFeatures}, data)));
  EXPECT_EQ(f.shape(), (Shape{4, 4}));
  const Var<double> seq(Tensor<double>::normal({3, 5, 4}, data));
  const Var<double> h = heads.trajectory_features(seq, IndexTensor::from_data({3}, {5, 2, 1}));
  EXPECT_EQ(h.shape(), (Shape{3, 3}));
  const Tensor<double> d = Tensor<double>::normal({4, 3, 2}, data);
  const Var<double> c = heads.pair_affinity(f, h, d);
  ASSERT_EQ(c.shape(), (Shape{4, 3}));
  for (int64_t i = 0; i < 4; ++i)
    for (int64_t j = 0; j < 3; ++j) {
      const Tensor<double> dij = Tensor<double>::from_data({1, 1, 2}, {d.at({i, j, 0}), d.at({i, j, 1})});
      const Var<double> one = heads.pair_affinity(index_select(f, 0, IndexTensor::from_data({1}, {i})),
                                                  index_select(h, 0, IndexTensor::from_data({1}, {j})), dij);
      EXPECT_NEAR(one.value()[0], c.value().at({i, j}), 1e-12);
    }
  EXPECT_EQ(heads.newborn_affinity(f).shape(), (Shape{4}));
  const Refinement<double> r = heads.refine(h);
  EXPECT_EQ(r.score.shape(), (Shape{3}));
  EXPECT_EQ(r.offsets.shape(), (Shape{3, 2, 2}));
  EXPECT_EQ(heads.forecast(h).shape(), (Shape{3, 3, 2}));
  // PyTorch-style names of the six parts.
  for (const char* name :
       {"merge.fc0.weight", "lstm.weight_ih_l0", "pair.fc0.weight", "unary.fc0.weight", "refine.fc1.bias", "predict.fc0.weight"}) {
    bool found = false;
    for (auto& [n, p] : heads.named_parameters()) found |= n == name;
    EXPECT_TRUE(found) << name;
  }
}

TEST(TrackHeads, ANewModelNeitherMovesNorForecastsMotion) {
  TrackHeadsConfig c = tiny();
  c.zero_init_outputs = true;
  Rng rng(5);
  TrackHeads<double> heads(c, rng);
  const Var<double> h(Tensor<double>::normal({3, c.trajectory_feature}, rng));  // [M, H]
  const Refinement<double> r = heads.refine(h);
  const Var<double> forecast = heads.forecast(h);  // [M, W, 2]
  for (const Tensor<double>* t : {&r.score.value(), &r.offsets.value(), &forecast.value()})
    for (int64_t i = 0; i < t->numel(); ++i) EXPECT_EQ(t->data()[i], 0.0);
  // The hidden layers keep their random initialisation.
  double hidden = 0;
  for (auto& [name, p] : heads.named_parameters())
    if (name.rfind("refine.fc0.weight", 0) == 0)
      for (int64_t i = 0; i < p->value().numel(); ++i) hidden += std::abs(p->value().data()[i]);
  EXPECT_GT(hidden, 0.0);
}

TEST(TrackHeads, SampleBevReadsTheDetectionGridsCells) {
  const DetectionGrid g = small_grid();
  Rng data(3);
  const Tensor<double> map = Tensor<double>::normal({1, 8, 16, 2}, data);  // channels-last
  // The centre of cell (row 3, col 5): x = -4 + 5.5 * 0.5, y = -2 + 3.5 * 0.5; and a point off the map.
  const Var<double> xy(Tensor<double>::from_data({2, 2}, {-4 + 5.5 * 0.5, -2 + 3.5 * 0.5, 100.0, 100.0}));
  const Var<double> s = sample_bev(Var<double>(map), g, xy);
  ASSERT_EQ(s.shape(), (Shape{2, 2}));
  EXPECT_NEAR(s.value().at({0, 0}), map.at({0, 3, 5, 0}), 1e-12);
  EXPECT_NEAR(s.value().at({0, 1}), map.at({0, 3, 5, 1}), 1e-12);
  EXPECT_EQ(s.value().at({1, 0}), 0.0);
}

TEST(TrackHeads, EveryHeadsGradientInDouble) {
  Rng rng(4);
  TrackHeads<double> heads(tiny(), rng);
  const DetectionGrid g = small_grid();
  Rng data(5);
  std::vector<std::pair<std::string, Var<double>*>> params = heads.named_parameters();
  const Tensor<double> velocity = Tensor<double>::normal({3, kVelocityFeatures}, data);
  const Tensor<double> d = Tensor<double>::normal({3, 2, 2}, data);
  const Tensor<double> weights = Tensor<double>::normal({31}, data);  // a random projection of the 31 outputs
  const IndexTensor lengths = IndexTensor::from_data({2}, {3, 1});
  // Inputs: the map, the detection points (off the cell grid's kinks), a track's sequence; then every parameter.
  std::vector<Tensor<double>> inputs = {Tensor<double>::normal({1, 8, 16, 5}, data),
                                        Tensor<double>::from_data({3, 2}, {-2.13, 0.37, 1.21, -0.88, 3.04, 1.66}),
                                        Tensor<double>::normal({2, 3, 4}, data)};
  GradcheckOptions options;
  options.input_names = {"map", "xy", "sequences"};
  for (auto& [name, p] : params) {
    inputs.push_back(p->value().clone());
    options.input_names.push_back(name);
  }
  const GradcheckResult r = gradcheck(
      "track heads",
      [&](const std::vector<Var<double>>& v) {
        for (size_t i = 0; i < params.size(); ++i) *params[i].second = v[i + 3];
        const Var<double> f = heads.object_features(sample_bev(v[0], g, v[1]), Var<double>(velocity));  // [3, 4]
        const Var<double> h = heads.trajectory_features(v[2], lengths);                                 // [2, 3]
        const Refinement<double> ref = heads.refine(h);
        std::vector<Var<double>> parts = {reshape(heads.pair_affinity(f, h, d), {6}), heads.newborn_affinity(f), ref.score,
                                          reshape(ref.offsets, {8}), reshape(heads.forecast(h), {12})};
        const Var<double> all = concat(parts, 0);  // [31]
        return sum(all * Var<double>(weights));
      },
      inputs, options);
  EXPECT_TRUE(r.ok) << r.message;
}
