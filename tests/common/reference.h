// Reading the PyTorch reference files of tests/data/ (written by scripts/make_reference.py).
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "autograd/autograd.h"

namespace pnp::testing {

inline nlohmann::json load_reference(const std::string& file) {
  const std::string path = std::string(PNP_TEST_DATA_DIR) + "/" + file;
  std::ifstream in(path);
  if (!in) throw Error("cannot open reference file " + path + " (regenerate with /usr/bin/python3 scripts/make_reference.py)");
  nlohmann::json j = nlohmann::json::parse(in);
  if (j.value("format", "") != "pnp-reference" || j.value("version", 0) != 1) throw Error(path + ": not a pnp-reference version 1 file");
  return j;
}

template <class S>
Tensor<S> reference_tensor(const nlohmann::json& c, const std::string& name) {
  if (!c.at("tensors").contains(name)) throw Error("reference case " + c.at("name").get<std::string>() + " has no tensor " + name);
  const nlohmann::json& t = c.at("tensors").at(name);
  return Tensor<S>::from_data(t.at("shape").get<Shape>(), t.at("data").get<std::vector<S>>());
}

inline bool has_tensor(const nlohmann::json& c, const std::string& name) { return c.at("tensors").contains(name); }

// |ours - ref| <= rel |ref| + 1e-15 for every element.
inline void expect_close(const Tensor<double>& ours, const Tensor<double>& ref, const std::string& what, double rel = 1e-10) {
  ASSERT_EQ(ours.shape(), ref.shape()) << what;
  for (int64_t i = 0; i < ref.numel(); ++i) {
    const double tol = rel * std::abs(ref[i]) + 1e-15;
    ASSERT_LE(std::abs(ours[i] - ref[i]), tol) << what << " element " << i << ": ours " << ours[i] << " torch " << ref[i];
  }
}

}  // namespace pnp::testing
