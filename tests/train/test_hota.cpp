// HOTA (train/hota.h) on hand-made cases with known answers (tests/data/reference_hota.json,
// written by scripts/make_hota_reference.py from the numpy reference in
// scripts/nusc_track_reference.py, which agreed with TrackEval's own hota.py to 4e-16 when run by
// hand; each case also has its value derived by hand in the file).
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "train/hota.h"

using namespace pnp;

namespace {

HotaSequence sequence_of(const nlohmann::json& frames) {
  HotaSequence out;
  for (const auto& f : frames) {
    HotaFrame frame;
    for (const auto& b : f.at("gt")) frame.gt.push_back({b[0].get<int64_t>(), b[1].get<double>(), b[2].get<double>()});
    for (const auto& b : f.at("pred")) frame.pred.push_back({b[0].get<int64_t>(), b[1].get<double>(), b[2].get<double>()});
    out.push_back(frame);
  }
  return out;
}

}  // namespace

TEST(Hota, HandMadeCasesWithKnownAnswers) {
  const std::string path = std::string(PNP_TEST_DATA_DIR) + "/reference_hota.json";
  std::ifstream in(path);
  ASSERT_TRUE(in) << "cannot open " << path << " (regenerate with /usr/bin/python3 scripts/make_hota_reference.py)";
  const nlohmann::json file = nlohmann::json::parse(in);
  ASSERT_EQ(file.at("format"), "pnp-hota-reference");
  ASSERT_GE(file.at("cases").size(), 6u);
  for (const auto& c : file.at("cases")) {
    std::vector<HotaCounts> sequences;
    if (c.contains("sequences"))
      for (const auto& s : c.at("sequences")) sequences.push_back(hota_sequence(sequence_of(s)));
    else
      sequences.push_back(hota_sequence(sequence_of(c.at("frames"))));
    const HotaMetrics m = hota_combine(sequences);
    const auto& e = c.at("expected");
    const std::string name = c.at("name");
    EXPECT_NEAR(m.hota, e.at("hota").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.det_a, e.at("deta").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.ass_a, e.at("assa").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.loc_a, e.at("loca").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.det_re, e.at("detre").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.det_pr, e.at("detpr").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.ass_re, e.at("assre").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.ass_pr, e.at("asspr").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.hota0, e.at("hota0").get<double>(), 1e-12) << name;
    EXPECT_NEAR(m.loc_a0, e.at("loca0").get<double>(), 1e-12) << name;
  }
}

TEST(Hota, TheAlphaGridAndAPerfectSequence) {
  EXPECT_DOUBLE_EQ(hota_alpha(0), 0.05);
  EXPECT_DOUBLE_EQ(hota_alpha(kHotaAlphas - 1), 0.95);
  HotaSequence s(3);
  for (int f = 0; f < 3; ++f) s[size_t(f)].gt = {{7, double(f), 0}}, s[size_t(f)].pred = {{9, double(f), 0}};
  const HotaMetrics m = hota_combine({hota_sequence(s)});
  EXPECT_EQ(m.hota, 1.0);
  EXPECT_EQ(m.tp, 3);
  EXPECT_EQ(m.fp + m.fn, 0);
}
