// A profile's bytes (api/profile_blob.hpp) read back to the same profile, so that every view
// written from it (the JSON and CSV profile, a trajectory) is the same text; anything else is
// refused.
#include "optrack/api/profile_blob.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <stdexcept>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"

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

// The bytes of OTP1, the layout written before OTP2 (api/profile_blob.hpp), by hand.
std::string otp1_bytes(const Profile& p) {
  std::string out = "OTP1";
  const auto u32 = [&out](std::size_t v) {
    const auto w = static_cast<uint32_t>(v);
    out.append(reinterpret_cast<const char*>(&w), sizeof w);
  };
  const auto f64 = [&out](double v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); };
  for (const std::size_t n : {p.s.size(), p.x.size(), p.u.size(), p.t.size(), static_cast<std::size_t>(p.tau.rows()),
                              static_cast<std::size_t>(p.tau.cols()), p.active.size()}) {
    u32(n);
  }
  out += static_cast<char>((p.linear_x ? 1 : 0) | (p.control.size() > 0 ? 2 : 0));
  for (const auto* v : {&p.s, &p.x, &p.u, &p.t}) {
    for (const double d : *v) f64(d);
  }
  for (Eigen::Index r = 0; r < p.tau.rows(); ++r) {
    for (Eigen::Index c = 0; c < p.tau.cols(); ++c) f64(p.tau(r, c));
  }
  for (const auto& a : p.active) {
    out += static_cast<char>(a ? 1 + static_cast<int>(a->kind) : 0);
    u32(a ? static_cast<std::size_t>(a->joint) : 0);
  }
  if (p.control.size() > 0) {
    u32(static_cast<std::size_t>(p.control.rows()));
    u32(static_cast<std::size_t>(p.control.cols()));
    for (Eigen::Index r = 0; r < p.control.rows(); ++r) {
      for (Eigen::Index c = 0; c < p.control.cols(); ++c) f64(p.control(r, c));
    }
  }
  return out;
}

// Bit for bit, NaN payloads and signed zeros included (== would call NaN unequal, -0 equal to 0).
void expect_same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(std::bit_cast<uint64_t>(a[i]), std::bit_cast<uint64_t>(b[i])) << "value " << i;
  }
}

void expect_same_profile(const Profile& back, const Profile& p) {
  expect_same_bits(back.s, p.s);
  expect_same_bits(back.x, p.x);
  expect_same_bits(back.u, p.u);
  expect_same_bits(back.t, p.t);
  ASSERT_EQ(back.tau.rows(), p.tau.rows());
  ASSERT_EQ(back.tau.cols(), p.tau.cols());
  for (Eigen::Index c = 0; c < p.tau.cols(); ++c) {
    expect_same_bits(std::vector<double>(back.tau.col(c).begin(), back.tau.col(c).end()),
                     std::vector<double>(p.tau.col(c).begin(), p.tau.col(c).end()));
  }
  EXPECT_EQ(back.control, p.control);
  EXPECT_EQ(back.linear_x, p.linear_x);
  ASSERT_EQ(back.active.size(), p.active.size());
  for (std::size_t i = 0; i < p.active.size(); ++i) {
    ASSERT_EQ(back.active[i].has_value(), p.active[i].has_value()) << "entry " << i;
    if (p.active[i]) {
      EXPECT_EQ(back.active[i]->kind, p.active[i]->kind);
      EXPECT_EQ(back.active[i]->joint, p.active[i]->joint);
    }
  }
}

// The profile of the benchmarks' small reachability job (bench/small_jobs.py: 60 samples, 2
// joints, torque limits), solved.
Profile small_job_profile() {
  nlohmann::json q = nlohmann::json::array();
  for (int i = 0; i < 60; ++i) {
    const double s = i / 59.0;
    q.push_back({0.5 * std::sin(3 * s), s - 0.2 * s * s});
  }
  const nlohmann::json request{{"q", q},
                               {"model", {{"inertia", {{1, 0.1}, {0.1, 0.5}}}}},
                               {"limits", {{"torque_min", {-2, -1}}, {"torque_max", {2, 1.5}}}}};
  const auto out = optrack::api::solve_request(optrack::api::parse_problem(request));
  EXPECT_EQ(out.result.status, optrack::engine::SolveStatus::kOptimal);
  return out.result.profile;
}

TEST(ProfileBlob, ASolvedProfileTakesUnderHalfOfItsDoublesAndComesBackBitForBit) {
  const Profile p = small_job_profile();
  ASSERT_GT(p.s.size(), 1000u);
  const std::string bytes = optrack::api::encode_profile(p);
  const std::string v1 = otp1_bytes(p);
  // OTP1 held 8 bytes per double and 5 per active entry (107,570 bytes for this profile).
  EXPECT_LT(bytes.size(), v1.size() / 2) << bytes.size() << " of " << v1.size();
  expect_same_profile(optrack::api::decode_profile(bytes), p);
}

TEST(ProfileBlob, RowsStoredAsOtp1AreStillRead) {
  for (const bool tau : {true, false}) {
    Profile p = sample_profile(tau, !tau);
    if (tau) {
      p.control.resize(static_cast<Eigen::Index>(p.s.size()), 1);
      for (Eigen::Index i = 0; i < p.control.rows(); ++i) p.control(i, 0) = 0.5 - 0.01 * static_cast<double>(i);
    }
    expect_same_profile(optrack::api::decode_profile(otp1_bytes(p)), p);
  }
  expect_same_profile(optrack::api::decode_profile(otp1_bytes(small_job_profile())), small_job_profile());
}

TEST(ProfileBlob, AnyDoublesComeBackBitForBit) {
  // Values no predictor likes: random bit patterns (NaNs with payloads among them), the
  // specials, and sign and exponent jumps between neighbours, in columns of every length up
  // to a few (the predictions of the first values use fewer neighbours).
  std::mt19937_64 rng(20261218);
  const double specials[] = {0.0, -0.0, std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(),
                             std::bit_cast<double>(uint64_t{0x7ff0000000000001}), std::bit_cast<double>(~uint64_t{0}),
                             std::numeric_limits<double>::denorm_min(), -std::numeric_limits<double>::max(),
                             std::numeric_limits<double>::max(), 1e-300, -1e300};
  for (int trial = 0; trial < 200; ++trial) {
    const int n = trial < 10 ? trial : static_cast<int>(rng() % 300);
    Profile p;
    for (int i = 0; i < n; ++i) {
      const uint64_t pick = rng() % 4;
      const double v = pick == 0   ? std::bit_cast<double>(rng())
                       : pick == 1 ? specials[rng() % std::size(specials)]
                       : pick == 2 ? static_cast<double>(i) * 1e-3 + 1.0 / 3.0
                                   : -std::ldexp(1.0, static_cast<int>(rng() % 2000) - 1000);
      p.s.push_back(v);
      p.x.push_back(std::bit_cast<double>(rng()));
      p.u.push_back(-v);
      p.t.push_back(static_cast<double>(i) / 7.0);
      p.active.emplace_back(rng() % 3 == 0 ? std::nullopt
                                           : std::optional<BindingRow>(BindingRow{static_cast<RowKind>(rng() % 4),
                                                                                  static_cast<int>(rng() % 3)}));
    }
    if (trial % 2 == 0) {
      p.tau.resize(n, 3);
      for (Eigen::Index i = 0; i < p.tau.size(); ++i) p.tau.data()[i] = std::bit_cast<double>(rng());
    }
    SCOPED_TRACE(trial);
    expect_same_profile(optrack::api::decode_profile(optrack::api::encode_profile(p)), p);
  }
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
  std::string wide = good;
  wide[4 + 5 * 4] = '\xff';  // tau columns far beyond the bytes
  wide[4 + 5 * 4 + 3] = '\x7f';
  EXPECT_THROW(optrack::api::decode_profile(wide), std::invalid_argument);
  std::string order = good;
  order[4 + 7 * 4 + 1] = '\x09';  // s's prediction order
  EXPECT_THROW(optrack::api::decode_profile(order), std::invalid_argument);
  std::string active = good;
  active[4 + 6 * 4] = '\x7f';  // more active entries than nodes
  EXPECT_THROW(optrack::api::decode_profile(active), std::invalid_argument);
  // Every cut of the bytes is refused, none read past the end (ASan builds check it).
  for (std::size_t n = 0; n < good.size(); ++n) {
    EXPECT_THROW(optrack::api::decode_profile(good.substr(0, n)), std::invalid_argument) << n;
  }
  const std::string v1 = otp1_bytes(sample_profile(true, false));
  EXPECT_THROW(optrack::api::decode_profile(v1.substr(0, v1.size() - 1)), std::invalid_argument);
}

}  // namespace
