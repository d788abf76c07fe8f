#pragma once
// Small problems and HTTP helpers for the API tests.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "server_process.hpp"

namespace optrack::testing {

/// A 2-joint path with `n` samples and a constant-inertia torque model (reachability solves
/// it in well under a millisecond; with derivative weighting it goes to collocation).
inline nlohmann::json small_problem(int n = 60, double weight = 0.0, bool viscous = false) {
  nlohmann::json q = nlohmann::json::array();
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / (n - 1);
    q.push_back({0.5 * std::sin(3.0 * s), 1.0 * s - 0.2 * s * s});
  }
  nlohmann::json j{{"name", "small"},
                   {"q", q},
                   {"model", {{"inertia", {{1.0, 0.1}, {0.1, 0.5}}},
                              {"viscous", {{viscous ? 0.3 : 0.0, 0.0}, {0.0, viscous ? 0.2 : 0.0}}}}},
                   {"limits", {{"torque_min", {-2.0, -1.0}}, {"torque_max", {2.0, 1.5}}}}};
  if (weight > 0) j["options"] = {{"derivative_weight", weight}};
  return j;
}

inline nlohmann::json body(const httplib::Result& r) { return nlohmann::json::parse(r->body); }

/// GET `url`, expecting 200; its body (null, with the failure recorded, otherwise).
inline nlohmann::json get(httplib::Client& c, const std::string& url) {
  auto r = c.Get(url);
  EXPECT_TRUE(r) << url;
  if (!r) return {};
  EXPECT_EQ(r->status, 200) << url << " " << r->body;
  return body(r);
}

/// POST `json` to `url`, expecting 202; the id of the job it queued ("" otherwise).
inline std::string post_id(httplib::Client& c, const std::string& url, const std::string& json) {
  auto r = c.Post(url, json, "application/json");
  EXPECT_TRUE(r);
  if (!r) return {};
  EXPECT_EQ(r->status, 202) << r->body;
  return body(r).value("id", "");
}

/// Long-polls a job until it is terminal (bounded by the server's wait and `rounds`).
inline nlohmann::json wait_job(httplib::Client& c, const std::string& id, int rounds = 20) {
  nlohmann::json j;
  for (int i = 0; i < rounds; ++i) {
    auto r = c.Get("/v1/jobs/" + id + "?wait=10");
    if (!r || r->status != 200) continue;
    j = body(r);
    if (j["done"].get<bool>()) return j;
  }
  return j;
}

}  // namespace optrack::testing
