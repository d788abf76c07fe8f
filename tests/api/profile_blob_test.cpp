// A profile's bytes (api/profile_blob.hpp) read back to the same profile, so that every view
// written from it (the JSON and CSV profile, a trajectory) is the same text; anything else is
// refused.
#include "optrack/api/profile_blob.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "optrack/api/problem_json.hpp"

namespace {

using optrack::engine::BindingRow;
using optrack::engine::Profile;
using optrack::engine::RowKind;

Profile sample_profile(bool with_tau, bool linear_x) {
  Profile p;
  const int n = 7;
  for (int i = 0; i < n; ++i) {
    p.s.push_back(i / 6.0);
    p.x.push_back(i == 0 ? 0.0 : std::sqrt(static_cast<double>(i)) * 1e-3 + 1.0 / 3.0);
    p.u.push_back(i % 2 ? -0.1 / 7.0 : 1e300);
    p.t.push_back(i * 0.123456789012345678);
    if (i == 2) {
      p.active.emplace_back(std::nullopt);
    } else {
      p.active.emplace_back(BindingRow{static_cast<RowKind>(i % 3), i % 2});
    }
  }
  p.u[3] = -0.0;
  p.x[4] = std::numeric_limits<double>::denorm_min();
  if (with_tau) {
    p.tau.resize(n, 2);
    for (int i = 0; i < n; ++i) {
      p.tau(i, 0) = 0.1 * i - 1.0 / 7.0;
      p.tau(i, 1) = -1e-17 * i;
    }
  }
  p.linear_x = linear_x;
  return p;
}

TEST(ProfileBlob, RoundTripGivesTheSameViews) {
  for (const bool tau : {true, false}) {
    for (const bool linear : {false, true}) {
      optrack::engine::SolveResult r;
      r.profile = sample_profile(tau, linear);
      optrack::engine::SolveResult back;
      back.profile = optrack::api::decode_profile(optrack::api::encode_profile(r.profile));
      EXPECT_EQ(back.profile.s, r.profile.s);
      EXPECT_EQ(back.profile.x, r.profile.x);
      EXPECT_EQ(back.profile.u, r.profile.u);
      EXPECT_EQ(back.profile.t, r.profile.t);
      EXPECT_EQ(back.profile.tau, r.profile.tau);
      EXPECT_EQ(back.profile.linear_x, linear);
      ASSERT_EQ(back.profile.active.size(), r.profile.active.size());
      for (size_t i = 0; i < r.profile.active.size(); ++i) {
        ASSERT_EQ(back.profile.active[i].has_value(), r.profile.active[i].has_value());
        if (r.profile.active[i]) {
          EXPECT_EQ(back.profile.active[i]->kind, r.profile.active[i]->kind);
          EXPECT_EQ(back.profile.active[i]->joint, r.profile.active[i]->joint);
        }
      }
      EXPECT_EQ(optrack::api::profile_json(back).dump(), optrack::api::profile_json(r).dump());
      EXPECT_EQ(optrack::api::profile_csv(back), optrack::api::profile_csv(r));
    }
  }
}

TEST(ProfileBlob, AVelocityReferenceProfileKeepsItsControlSignal) {
  // The control matrix (u per node) and the row kind "control" survive the bytes, and the JSON
  // and CSV views show them (docs/formats.md §2.8, §6.3).
  optrack::engine::SolveResult r;
  r.profile = sample_profile(true, false);
  r.profile.active[3] = BindingRow{RowKind::kControl, 1};
  r.profile.control.resize(static_cast<Eigen::Index>(r.profile.s.size()), 2);
  for (Eigen::Index i = 0; i < r.profile.control.rows(); ++i) {
    r.profile.control(i, 0) = 0.221 - 0.01 * static_cast<double>(i);
    r.profile.control(i, 1) = -1.0 / 3.0;
  }
  optrack::engine::SolveResult back;
  back.profile = optrack::api::decode_profile(optrack::api::encode_profile(r.profile));
  EXPECT_EQ(back.profile.control, r.profile.control);
  ASSERT_TRUE(back.profile.active[3].has_value());
  EXPECT_EQ(back.profile.active[3]->kind, RowKind::kControl);
  const auto j = optrack::api::profile_json(back);
  EXPECT_EQ(j["control"][2][0].get<double>(), r.profile.control(2, 0));
  EXPECT_EQ(j["active"][3]["kind"], "control");
  const std::string csv = optrack::api::profile_csv(back);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "s,x,sdot,sddot,t,tau1,tau2,u1,u2,active_kind,active_joint");
  // Read back from the result JSON as tracking does.
  nlohmann::json solution = optrack::api::summary_json(back, 0.0);
  solution["profile"] = j;
  solution["status"] = "optimal";
  const auto again = optrack::api::solution_from_json(solution);
  EXPECT_EQ(again.profile.control, r.profile.control);
}

TEST(ProfileBlob, EmptyProfileRoundTrips) {
  const Profile p;
  const Profile back = optrack::api::decode_profile(optrack::api::encode_profile(p));
  EXPECT_TRUE(back.s.empty());
  EXPECT_EQ(back.tau.size(), 0);
  EXPECT_TRUE(back.active.empty());
}

TEST(ProfileBlob, RefusesOtherBytes) {
  const std::string good = optrack::api::encode_profile(sample_profile(true, false));
  EXPECT_THROW(optrack::api::decode_profile(""), std::invalid_argument);
  EXPECT_THROW(optrack::api::decode_profile("{\"s\":[]}"), std::invalid_argument);
  EXPECT_THROW(optrack::api::decode_profile(good.substr(0, good.size() - 1)), std::invalid_argument);
  EXPECT_THROW(optrack::api::decode_profile(good + "x"), std::invalid_argument);
  std::string huge = good;
  huge[4] = '\xff';  // a node count far beyond the bytes
  huge[5] = '\xff';
  huge[6] = '\xff';
  EXPECT_THROW(optrack::api::decode_profile(huge), std::invalid_argument);
}

}  // namespace
