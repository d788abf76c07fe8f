#include "optrack/api/robot_json.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"

#include <gtest/gtest.h>

#include "../common/sanitized.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>

namespace optrack::api::internal {
const std::vector<std::pair<std::string, std::string>>& embedded_robot_models();
}

namespace {

using nlohmann::json;
using optrack::api::FieldError;
using optrack::api::ValidationError;
using optrack::engine::Payload;
using optrack::engine::RigidBodyModel;
using optrack::engine::RobotDescription;
using optrack::engine::TorqueCoefficients;

constexpr double kDeg = std::numbers::pi / 180.0;

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json model_file() { return json::parse(read_text(OPTRACK_SOURCE_DIR "/models/irb140.json")); }

// The derived_checks tool: 0.75 kg, 45 mm out of the flange, i.e. along the flange normal
// (tool0 z). Its inertia is not given in the file, so it is a point mass here.
Payload check_tool() {
  Payload p;
  p.mass_kg = 0.75;
  p.com_m = Eigen::Vector3d(0.0, 0.0, 0.045);
  return p;
}

RobotDescription without_armature(RobotDescription d) {
  for (auto& j : d.joints) j.armature_kg_m2 = 0.0;
  return d;
}

// A number as printed in the file's free text, with half a unit of its last digit.
struct Printed {
  double value;
  double half_unit;
};

// "[0, -18.14, ...] ..." -> the numbers and their printed precision. An entry printed
// without decimals ("0") gets the finest precision of the list.
std::vector<Printed> printed_numbers(const std::string& text) {
  std::vector<Printed> out;
  const auto open = text.find('['), close = text.find(']');
  std::stringstream ss(text.substr(open + 1, close - open - 1));
  std::string cell;
  double finest = 0.5;
  while (std::getline(ss, cell, ',')) {
    const auto dot = cell.find('.');
    const int decimals =
        dot == std::string::npos ? 0 : static_cast<int>(cell.find_last_of("0123456789") - dot);
    const double half = 0.5 * std::pow(10.0, -decimals);
    if (decimals > 0) finest = std::min(finest, half);
    out.push_back({std::stod(cell), decimals > 0 ? half : -1.0});
  }
  for (auto& p : out) {
    if (p.half_unit < 0.0) p.half_unit = finest;
  }
  return out;
}

std::vector<std::string> pointers(const ValidationError& e) {
  std::vector<std::string> out;
  for (const FieldError& f : e.errors()) out.push_back(f.pointer);
  return out;
}

bool has_pointer(const ValidationError& e, const std::string& p) {
  const auto ps = pointers(e);
  return std::find(ps.begin(), ps.end(), p) != ps.end();
}

// --- (d) IRB140 against the model file ---------------------------------------------------

TEST(BuiltinIrb140, EmbeddedFileIsTheRepositoryFile) {
  const auto& files = optrack::api::internal::embedded_robot_models();
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].first, "irb140.json");
  EXPECT_EQ(files[0].second, read_text(OPTRACK_SOURCE_DIR "/models/irb140.json"));
}

TEST(BuiltinIrb140, UsesTheFileGroups) {
  const RobotDescription r = optrack::api::builtin_robot("irb140");
  const json f = model_file();
  ASSERT_EQ(r.dof(), 6);
  EXPECT_EQ(r.name, "irb140");
  const json& lim = f["limits"];
  const json& dyn = f["dynamics"];
  for (int i = 0; i < 6; ++i) {
    const auto& j = r.joints[i];
    EXPECT_EQ(j.name, "joint_" + std::to_string(i + 1));
    EXPECT_DOUBLE_EQ(j.limits.lower, lim["position_deg"]["lower"][i].get<double>() * kDeg);
    EXPECT_DOUBLE_EQ(j.limits.upper, lim["position_deg"]["upper"][i].get<double>() * kDeg);
    EXPECT_DOUBLE_EQ(j.limits.velocity, lim["velocity_deg_s"]["IRB140"][i].get<double>() * kDeg);
    // The file's rounded rad/s copy agrees to its 4 decimals.
    EXPECT_NEAR(j.limits.velocity, lim["velocity_deg_s"]["IRB140_rad_s"][i].get<double>(), 5e-5);
    EXPECT_EQ(j.limits.torque_max, dyn["joint_torque_limits_N_m"]["placeholder"][i].get<double>());
    EXPECT_EQ(j.limits.torque_min, -j.limits.torque_max);
    EXPECT_FALSE(j.limits.acceleration.has_value());
    EXPECT_EQ(j.friction.coulomb, dyn["friction"]["placeholder_Fc_N_m"][i].get<double>());
    EXPECT_EQ(j.friction.viscous, dyn["friction"]["placeholder_Fv_N_m_s_rad"][i].get<double>());
    EXPECT_EQ(j.armature_kg_m2,
              dyn["armature_reflected_motor_inertia_kg_m2"]["placeholder"][i].get<double>());
    const json& link = dyn["links"]["link_" + std::to_string(i + 1)];
    EXPECT_EQ(j.link.mass_kg, link["mass"].get<double>());
    EXPECT_EQ(j.link.inertia_kg_m2(0, 2), link["inertia"]["ixz"].get<double>());
    EXPECT_EQ(j.link.inertia_kg_m2(2, 0), link["inertia"]["ixz"].get<double>());
  }
  double total = 0.0;
  for (const auto& j : r.joints) total += j.link.mass_kg;
  total += dyn["links"]["base_link"]["mass"].get<double>();
  EXPECT_NEAR(total, dyn["links"]["sum_mass_kg"].get<double>(), 0.005);
}

TEST(BuiltinIrb140, FlangeAtZeroAndToolFrameIsTool0) {
  const RigidBodyModel m(optrack::api::builtin_robot("irb140"));
  const json f = model_file();
  const Eigen::Isometry3d t = m.tool_pose(Eigen::VectorXd::Zero(6));
  const json& expected = f["kinematics"]["joint_chain_rosi"]["flange_position_at_zero_m"];
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(t.translation()[k], expected[k].get<double>(), 1e-15);
  // tool0: z out of the flange (base +x at zero), x down (base -z).
  EXPECT_LT((t.linear().col(2) - Eigen::Vector3d::UnitX()).norm(), 1e-15);
  EXPECT_LT((t.linear().col(0) + Eigen::Vector3d::UnitZ()).norm(), 1e-15);
}

TEST(BuiltinIrb140, KinematicsMatchRosiChainAndStandardDh) {
  // Two independent descriptions of the same arm from the file: the ROS-Industrial URDF
  // chain and the standard DH table (with its stated link_6 orientation offset).
  const RigidBodyModel m(optrack::api::builtin_robot("irb140"));
  const json f = model_file();
  RobotDescription rosi;
  rosi.name = "rosi";
  for (const json& j : f["kinematics"]["joint_chain_rosi"]["joints"]) {
    optrack::engine::JointDescription d;
    d.name = j["name"].get<std::string>();
    for (int k = 0; k < 3; ++k) {
      d.origin.xyz_m[k] = j["origin_xyz"][k].get<double>();
      d.axis[k] = j["axis"][k].get<double>();
    }
    rosi.joints.push_back(d);
  }
  const RigidBodyModel mr(rosi);
  Eigen::Matrix3d dh6_to_link6;  // R_urdf_link6 = R_dh6 * this
  dh6_to_link6 << 0, 0, -1, 0, 1, 0, 1, 0, 0;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  double worst_rosi = 0.0, worst_dh = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd q(6);
    for (int i = 0; i < 6; ++i) q[i] = u(rng);
    const Eigen::Isometry3d link6 = m.link_poses(q).back();
    const Eigen::Isometry3d link6_rosi = mr.link_poses(q).back();
    worst_rosi = std::max(worst_rosi, (link6.matrix() - link6_rosi.matrix()).cwiseAbs().maxCoeff());
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 6; ++i) {
      const json& row = f["kinematics"]["dh_standard"]["rows"][i];
      const double theta = q[i] + row["offset_deg"].get<double>() * kDeg;
      // T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)  (dh_standard.convention)
      t = t * Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()) *
          Eigen::Translation3d(0.0, 0.0, row["d"].get<double>()) *
          Eigen::Translation3d(row["a"].get<double>(), 0.0, 0.0) *
          Eigen::AngleAxisd(row["alpha_deg"].get<double>() * kDeg, Eigen::Vector3d::UnitX());
    }
    worst_dh = std::max(worst_dh, (t.translation() - link6.translation()).cwiseAbs().maxCoeff());
    worst_dh =
        std::max(worst_dh, (t.linear() * dh6_to_link6 - link6.linear()).cwiseAbs().maxCoeff());
  }
  std::printf("IRB140 link_6 pose vs URDF chain %.3g, vs standard DH %.3g\n", worst_rosi, worst_dh);
  EXPECT_LT(worst_rosi, 1e-14);
  EXPECT_LT(worst_dh, 1e-14);
}

TEST(BuiltinIrb140, GravityAtZeroMatchesDerivedChecks) {
  // The entry is named "..._no_tool_N_m" but its text says "with a 0.75 kg tool at 45 mm on
  // the flange"; the numbers are the with-tool ones (without: g5 = -0.02, not -0.83).
  const json f = model_file();
  const std::vector<Printed> printed = printed_numbers(
      f["dynamics"]["derived_checks"]["gravity_holding_torque_q0_no_tool_N_m"].get<std::string>());
  ASSERT_EQ(printed.size(), 6u);
  const RigidBodyModel m(optrack::api::builtin_robot("irb140"), check_tool());
  const Eigen::VectorXd g = m.gravity_torque(Eigen::VectorXd::Zero(6));
  std::printf("IRB140 g(0) with 0.75 kg at 45 mm: [%.4f, %.4f, %.4f, %.4f, %.4f, %.4f]\n", g[0],
              g[1], g[2], g[3], g[4], g[5]);
  // Sign: the torque the motor must apply (the file's convention and ours).
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(g[i], printed[i].value, printed[i].half_unit) << "joint " << i + 1;
  }
}

TEST(BuiltinIrb140, GravityAtZeroWithoutToolIsTheDirectMomentSum) {
  // At q = 0 every frame of joint_chain_cad_frames is parallel to the base, so the holding
  // torque is -axis . sum_k (c_k - p_i) x (m_k g) over the links beyond joint i; summed here
  // straight from the file, independently of the recursion.
  const json f = model_file();
  const json& joints = f["kinematics"]["joint_chain_cad_frames"]["joints"];
  const json& links = f["dynamics"]["links"];
  std::vector<Eigen::Vector3d> p(6), c(6), axis(6);
  std::vector<double> mass(6);
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (int i = 0; i < 6; ++i) {
    for (int k = 0; k < 3; ++k) {
      acc[k] += joints[i]["origin_xyz"][k].get<double>();
      axis[i][k] = joints[i]["axis"][k].get<double>();
    }
    p[i] = acc;
    const json& l = links["link_" + std::to_string(i + 1)];
    mass[i] = l["mass"].get<double>();
    for (int k = 0; k < 3; ++k) c[i][k] = acc[k] + l["com"][k].get<double>();
  }
  const Eigen::Vector3d gravity(0, 0, -9.81);
  const RigidBodyModel m(optrack::api::builtin_robot("irb140"));
  const Eigen::VectorXd g = m.gravity_torque(Eigen::VectorXd::Zero(6));
  std::printf("IRB140 g(0) without tool: [%.4f, %.4f, %.4f, %.4f, %.4f, %.4f]\n", g[0], g[1], g[2],
              g[3], g[4], g[5]);
  for (int i = 0; i < 6; ++i) {
    double expected = 0.0;
    for (int k = i; k < 6; ++k) expected -= axis[i].dot((c[k] - p[i]).cross(mass[k] * gravity));
    EXPECT_NEAR(g[i], expected, 1e-12) << "joint " << i + 1;
  }
}

// Largest |g_i| over the working range (q2, q3, q5; q1, q4, q6 do not change the static
// torques of joints 2, 3, 5 at q4 = 0): 2 deg grid, then a 0.05 deg grid around the best.
double max_static_torque(const RigidBodyModel& m, int joint) {
  const auto& d = m.description();
  Eigen::VectorXd q = Eigen::VectorXd::Zero(6);
  Eigen::VectorXd g(6);
  const int idx[3] = {1, 2, 4};
  const auto eval = [&](const Eigen::Vector3d& x) {
    for (int k = 0; k < 3; ++k) q[idx[k]] = x[k];
    m.gravity_torque(q, g);
    return std::abs(g[joint]);
  };
  Eigen::Vector3d lo, hi;
  for (int k = 0; k < 3; ++k) {
    lo[k] = d.joints[idx[k]].limits.lower;
    hi[k] = d.joints[idx[k]].limits.upper;
  }
  Eigen::Vector3d best = Eigen::Vector3d::Zero();
  double best_v = -1.0;
  const auto search = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, double step) {
    Eigen::Vector3d x;
    for (x[0] = a[0]; x[0] <= b[0] + 1e-12; x[0] += step) {
      for (x[1] = a[1]; x[1] <= b[1] + 1e-12; x[1] += step) {
        for (x[2] = a[2]; x[2] <= b[2] + 1e-12; x[2] += step) {
          const double v = eval(x);
          if (v > best_v) {
            best_v = v;
            best = x;
          }
        }
      }
    }
  };
  search(lo, hi, 2.0 * kDeg);
  const Eigen::Vector3d c = best;
  search((c.array() - 2.0 * kDeg).max(lo.array()).matrix(),
         (c.array() + 2.0 * kDeg).min(hi.array()).matrix(), 0.05 * kDeg);
  return best_v;
}

TEST(BuiltinIrb140, MaxStaticGravityTorquesMatchDerivedChecks) {
  // About 13 million gravity-torque evaluations: a second in Release, more than the 600 s
  // test timeout in a sanitizer build (the model code is covered there by the tests above).
  if (optrack::testing::kSanitized) GTEST_SKIP() << "a grid search, too slow when sanitized";
  const json f = model_file();
  const json& checks = f["dynamics"]["derived_checks"]["max_static_gravity_torque_N_m"];
  const RobotDescription r = optrack::api::builtin_robot("irb140");
  Payload six;  // "6 kg payload 0.1 m beyond flange": along the flange normal (tool0 z)
  six.mass_kg = 6.0;
  six.com_m = Eigen::Vector3d(0.0, 0.0, 0.1);
  const RigidBodyModel bare(r), loaded(r, six);
  for (const int joint : {1, 2, 4}) {
    const double with = max_static_torque(loaded, joint);
    std::printf("IRB140 max |g_%d|: with 6 kg %.3f", joint + 1, with);
    // Printed to 0.1 N m.
    EXPECT_NEAR(with, checks["with_6kg_payload_0.1m_beyond_flange"][joint].get<double>(), 0.05);
    const json& bare_check = checks["no_payload"][joint];
    if (!bare_check.is_null()) {
      const double without = max_static_torque(bare, joint);
      std::printf(", without %.3f", without);
      EXPECT_NEAR(without, bare_check.get<double>(), 0.05);
    }
    std::printf("\n");
  }
}

TEST(BuiltinIrb140, MassMatrixDiagonalAtZeroIsConsistentWithDerivedChecks) {
  // derived_checks.mass_matrix_diag_q0 is "with the 0.75 kg tool" and without armature, but
  // the file does not give that tool's inertia. With the tool as a point mass the model is
  // below the printed values by r_i = printed_i - model_i; if the model is right, the r_i are
  // the tool's own moments of inertia about each joint axis. At q = 0 the axes fall in
  // three groups: joint 1 about tool0 x (base z), joints 2, 3, 5 about tool0 y (base y),
  // joints 4, 6 about tool0 z (the flange normal, base x). So within each group the r_i
  // must agree to their printed precision, and be >= 0.
  const json f = model_file();
  const std::vector<Printed> printed =
      printed_numbers(f["dynamics"]["derived_checks"]["mass_matrix_diag_q0"].get<std::string>());
  ASSERT_EQ(printed.size(), 6u);
  const RigidBodyModel m(without_armature(optrack::api::builtin_robot("irb140")), check_tool());
  const Eigen::VectorXd diag = m.mass_matrix(Eigen::VectorXd::Zero(6)).diagonal();
  std::printf(
      "IRB140 diag M(0), point-mass tool, no armature: [%.5f, %.5f, %.5f, %.6f, "
      "%.6f, %.7f]\n",
      diag[0], diag[1], diag[2], diag[3], diag[4], diag[5]);
  const std::vector<std::vector<int>> groups = {{0}, {1, 2, 4}, {3, 5}};
  const char* axis_name[] = {"x", "y", "z"};
  for (std::size_t g = 0; g < groups.size(); ++g) {
    double lo = 0.0, hi = std::numeric_limits<double>::infinity();  // moments are >= 0
    for (const int i : groups[g]) {
      const double r = printed[i].value - diag[i];
      lo = std::max(lo, r - printed[i].half_unit);
      hi = std::min(hi, r + printed[i].half_unit);
    }
    std::printf("  tool inertia about tool0 %s implied: [%.6f, %.6f] kg m^2\n", axis_name[g], lo,
                hi);
    EXPECT_LE(lo, hi) << "residuals of M(0) diagonal entries about tool0 " << axis_name[g]
                      << " disagree";
  }
  // With the armature placeholders the diagonal grows by exactly J_m.
  const RigidBodyModel ma(optrack::api::builtin_robot("irb140"), check_tool());
  const Eigen::VectorXd diag_a = ma.mass_matrix(Eigen::VectorXd::Zero(6)).diagonal();
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(diag_a[i] - diag[i], ma.description().joints[i].armature_kg_m2, 1e-14);
  }
}

TEST(BuiltinIrb140, PathCoefficientsCost) {
  const RigidBodyModel m(optrack::api::builtin_robot("irb140"), check_tool());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  constexpr int kSets = 64;
  std::vector<Eigen::VectorXd> q(kSets), fp(kSets), fpp(kSets);
  for (int k = 0; k < kSets; ++k) {
    q[k] = Eigen::VectorXd::NullaryExpr(6, [&] { return u(rng); });
    fp[k] = Eigen::VectorXd::NullaryExpr(6, [&] { return u(rng); });
    fpp[k] = Eigen::VectorXd::NullaryExpr(6, [&] { return u(rng); });
  }
  TorqueCoefficients out;
  m.path_coefficients(q[0], fp[0], fpp[0], out);
  Eigen::VectorXd tau(6);
  Eigen::MatrixXd mm(6, 6);
  optrack::engine::Jacobian jac(6, 6);
  double sink = 0.0;
  const auto time_us = [&](auto&& fn) {
    constexpr int kReps = 200000;
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < kReps; ++r) fn(r % kSets);
    const auto t1 = std::chrono::steady_clock::now();
    return std::chrono::duration<double, std::micro>(t1 - t0).count() / kReps;
  };
  const double t_pc = time_us([&](int k) {
    m.path_coefficients(q[k], fp[k], fpp[k], out);
    sink += out.a[0];
  });
  const double t_id = time_us([&](int k) {
    m.inverse_dynamics(q[k], fp[k], fpp[k], tau);
    sink += tau[0];
  });
  const double t_m = time_us([&](int k) {
    m.mass_matrix(q[k], mm);
    sink += mm(0, 0);
  });
  const double t_j = time_us([&](int k) {
    m.jacobian(q[k], jac);
    sink += jac(0, 0);
  });
  std::printf(
      "IRB140 cost per call [us]: path_coefficients %.3f, inverse_dynamics %.3f, "
      "mass_matrix %.3f, jacobian %.3f (sink %g)\n",
      t_pc, t_id, t_m, t_j, sink);
  RecordProperty("path_coefficients_us", std::to_string(t_pc));
  EXPECT_TRUE(std::isfinite(sink));
}

// --- (e) JSON ------------------------------------------------------------------------------

void expect_same(const RobotDescription& a, const RobotDescription& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.gravity_m_s2, b.gravity_m_s2);
  EXPECT_EQ(a.tool.xyz_m, b.tool.xyz_m);
  EXPECT_EQ(a.tool.rpy_rad, b.tool.rpy_rad);
  ASSERT_EQ(a.dof(), b.dof());
  for (int i = 0; i < a.dof(); ++i) {
    const auto &x = a.joints[i], &y = b.joints[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.origin.xyz_m, y.origin.xyz_m);
    EXPECT_EQ(x.origin.rpy_rad, y.origin.rpy_rad);
    EXPECT_EQ(x.axis, y.axis);
    EXPECT_EQ(x.limits.lower, y.limits.lower);
    EXPECT_EQ(x.limits.upper, y.limits.upper);
    EXPECT_EQ(x.limits.velocity, y.limits.velocity);
    EXPECT_EQ(x.limits.torque_min, y.limits.torque_min);
    EXPECT_EQ(x.limits.torque_max, y.limits.torque_max);
    EXPECT_EQ(x.limits.acceleration, y.limits.acceleration);
    EXPECT_EQ(x.friction.viscous, y.friction.viscous);
    EXPECT_EQ(x.friction.coulomb, y.friction.coulomb);
    EXPECT_EQ(x.armature_kg_m2, y.armature_kg_m2);
    EXPECT_EQ(x.link.mass_kg, y.link.mass_kg);
    EXPECT_EQ(x.link.com_m, y.link.com_m);
    EXPECT_EQ(x.link.inertia_kg_m2, y.link.inertia_kg_m2);
  }
}

const char* kPlanarArm = R"json({
  "name": "planar2",
  "description": "2-link planar arm, point masses at the link ends",
  "gravity_m_s2": [0, -9.81, 0],
  "joints": [
    {"name": "shoulder", "axis": [0, 0, 1],
     "limits": {"lower_rad": -3.0, "upper_rad": 3.0, "velocity_rad_s": 2.0, "torque_N_m": 80},
     "friction": {"viscous_N_m_s_rad": 0.5, "coulomb_N_m": 1.0},
     "link": {"mass_kg": 2.0, "com_m": [0.5, 0, 0]}},
    {"name": "elbow", "origin_xyz_m": [0.5, 0, 0], "axis": [0, 0, 2],
     "limits": {"torque_min_N_m": -30, "torque_max_N_m": 40, "acceleration_rad_s2": 12},
     "armature_kg_m2": 0.01,
     "link": {"mass_kg": 1.0, "com_m": [0.4, 0, 0],
              "inertia_kg_m2": {"ixx": 0.001, "iyy": 0.002, "izz": 0.002}}}
  ],
  "tool": {"origin_xyz_m": [0.4, 0, 0], "origin_rpy_rad": [0, 0, 0]}
})json";

TEST(RobotJson, ParsesTheDocumentedExample) {
  const RobotDescription r = optrack::api::parse_robot_json(json::parse(kPlanarArm));
  ASSERT_EQ(r.dof(), 2);
  EXPECT_EQ(r.gravity_m_s2, Eigen::Vector3d(0, -9.81, 0));
  EXPECT_EQ(r.joints[0].limits.torque_min, -80.0);
  EXPECT_EQ(r.joints[0].limits.torque_max, 80.0);
  EXPECT_EQ(r.joints[1].limits.torque_min, -30.0);
  EXPECT_EQ(r.joints[1].limits.torque_max, 40.0);
  EXPECT_EQ(r.joints[1].limits.acceleration, 12.0);
  EXPECT_TRUE(std::isinf(r.joints[1].limits.lower));
  EXPECT_TRUE(std::isinf(r.joints[1].limits.velocity));
  EXPECT_EQ(r.joints[1].axis, Eigen::Vector3d::UnitZ());  // normalised
  EXPECT_EQ(r.joints[1].link.inertia_kg_m2(1, 1), 0.002);
  EXPECT_EQ(r.joints[0].friction.coulomb, 1.0);
  EXPECT_EQ(r.tool.xyz_m, Eigen::Vector3d(0.4, 0, 0));
  // And it is a working model: stretched horizontally, static torque = sum of m g x.
  const RigidBodyModel m(r);
  const Eigen::VectorXd g = m.gravity_torque(Eigen::VectorXd::Zero(2));
  EXPECT_NEAR(g[0], 9.81 * (2.0 * 0.5 + 1.0 * 0.9), 1e-12);
  EXPECT_NEAR(g[1], 9.81 * 1.0 * 0.4, 1e-12);
}

TEST(RobotJson, RoundTripIsExact) {
  for (const RobotDescription& r : {optrack::api::builtin_robot("irb140"),
                                    optrack::api::parse_robot_json(json::parse(kPlanarArm))}) {
    const json j = optrack::api::robot_to_json(r);
    const RobotDescription back = optrack::api::parse_robot_json(json::parse(j.dump()));
    expect_same(r, back);
    EXPECT_EQ(optrack::api::robot_to_json(back).dump(), j.dump());
  }
}

// Found by fuzz/robot_json_fuzz (corpus file axis_not_unit.json): an axis normalised on the
// way in was normalised again when read back, and its last bits changed.
TEST(RobotJson, RoundTripIsExactForAnAxisThatIsNotAUnitVector) {
  for (const char* axis : {"[5, 0, 1]", "[1, 1, 1]", "[0.3, -7, 2e-3]", "[1e300, 1e300, 0]"}) {
    const RobotDescription r = optrack::api::parse_robot_json(json::parse(
        std::string(R"({"name": "one", "joints": [{"name": "j", "axis": )") + axis +
        R"(, "link": {"mass_kg": 1}}]})"));
    const json j = optrack::api::robot_to_json(r);
    const RobotDescription back = optrack::api::parse_robot_json(json::parse(j.dump()));
    EXPECT_EQ(back.joints[0].axis, r.joints[0].axis) << axis;
    EXPECT_EQ(optrack::api::robot_to_json(back).dump(), j.dump()) << axis;
    EXPECT_NEAR(r.joints[0].axis.norm(), 1.0, 1e-15) << axis;
  }
}

TEST(RobotJson, CollectsEveryErrorWithItsPointer) {
  json j = json::parse(kPlanarArm);
  j["joints"][0]["link"].erase("mass_kg");
  j["joints"][0]["axis"] = {0, 0, 0};
  j["joints"][1]["limits"] = {{"lower_rad", 1.0}, {"upper_rad", -1.0}, {"velocity_rad_s", 0}};
  j["joints"][1]["link"]["mass"] = 3.0;  // a typo for mass_kg
  j["joints"][1]["link"]["inertia_kg_m2"] = {{1.0, 0, 0}, {0, 0.1, 0}, {0, 0, 0.1}};
  j["joints"][1]["name"] = "shoulder";
  j["joints"][0]["friction"]["coulomb_N_m"] = -1.0;
  j["joints"][0]["limits"]["torque_min_N_m"] = -10.0;  // together with torque_N_m
  j["tool"]["origin_rpy_rad"] = {0, 0};
  j["gravity_m_s2"] = "down";
  try {
    optrack::api::parse_robot_json(j, "/model/robot");
    FAIL() << "expected ValidationError";
  } catch (const ValidationError& e) {
    for (const char* p :
         {"/model/robot/joints/0/link/mass_kg", "/model/robot/joints/0/axis",
          "/model/robot/joints/1/limits/upper_rad", "/model/robot/joints/1/limits/velocity_rad_s",
          "/model/robot/joints/1/link/mass", "/model/robot/joints/1/link/inertia_kg_m2",
          "/model/robot/joints/1/name", "/model/robot/joints/0/friction/coulomb_N_m",
          "/model/robot/joints/0/limits/torque_N_m", "/model/robot/tool/origin_rpy_rad",
          "/model/robot/gravity_m_s2"}) {
      EXPECT_TRUE(has_pointer(e, p)) << p << " missing in: " << e.what();
    }
    EXPECT_EQ(e.errors().size(), 11u) << e.what();
  }
}

TEST(RobotJson, StructuralErrors) {
  const auto first_pointer = [](const json& j) {
    try {
      optrack::api::parse_robot_json(j, "/model/robot");
    } catch (const ValidationError& e) {
      return e.errors().front().pointer;
    }
    return std::string("no error");
  };
  EXPECT_EQ(first_pointer(json::array()), "/model/robot");
  EXPECT_EQ(first_pointer(json{{"name", "x"}}), "/model/robot/joints");
  EXPECT_EQ(first_pointer(json{{"name", "x"}, {"joints", json::array({1})}}),
            "/model/robot/joints/0");
  json j = json::parse(kPlanarArm);
  j.erase("name");
  EXPECT_EQ(first_pointer(j), "/model/robot/name");
  j = json::parse(kPlanarArm);
  j["joints"][1]["limits"]["lower_deg"] = -90;
  EXPECT_EQ(first_pointer(j), "/model/robot/joints/1/limits/lower_deg");
  j = json::parse(kPlanarArm);
  j["joints"][1].erase("link");
  EXPECT_EQ(first_pointer(j), "/model/robot/joints/1/link");
  j = json::parse(kPlanarArm);
  j["joints"][0]["link"]["inertia_kg_m2"] = {{1, 0.1, 0}, {0, 1, 0}, {0, 0, 1}};  // asymmetric
  EXPECT_EQ(first_pointer(j), "/model/robot/joints/0/link/inertia_kg_m2");
  j = json::parse(kPlanarArm);
  j["a/b~c"] = 1;  // RFC 6901 escaping of the unknown key
  EXPECT_EQ(first_pointer(j), "/model/robot/a~1b~0c");
}

TEST(RobotJson, MutatedDocumentsFailOnlyWithValidationError) {
  // Random damage to a valid document must give a ValidationError or a valid description,
  // never another exception (every validate() rule is checked with a pointer first).
  std::mt19937 rng(99);
  const json base = json::parse(kPlanarArm);
  const json values[] = {json(),     json(-1.0),    json(0.0),      json(1e300),
                         json("x"),  json::array(), json::object(), json::array({1, 2, 3}),
                         json(true), json(-1e300)};
  const std::vector<json::json_pointer> targets = [&] {
    std::vector<json::json_pointer> out;
    const json flat = base.flatten();
    for (const auto& [key, value] : flat.items()) {
      json::json_pointer p(key);
      for (; !p.empty(); p = p.parent_pointer()) out.push_back(p);
    }
    return out;
  }();
  int accepted = 0, rejected = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    json j = base;
    const int edits = 1 + trial % 3;
    for (int e = 0; e < edits; ++e) {
      const auto& p = targets[rng() % targets.size()];
      if (j.contains(p)) j[p] = values[rng() % std::size(values)];
    }
    try {
      const RobotDescription r = optrack::api::parse_robot_json(j);
      EXPECT_NO_THROW(r.validate());
      ++accepted;
    } catch (const ValidationError&) {
      ++rejected;
    }
  }
  EXPECT_GT(rejected, 0);
  EXPECT_GT(accepted, 0);
}

TEST(RobotJson, BuiltinNamesAndResolve) {
  EXPECT_EQ(optrack::api::builtin_robot_names(), std::vector<std::string>{"irb140"});
  try {
    optrack::api::builtin_robot("irb6600");
    FAIL();
  } catch (const ValidationError& e) {
    ASSERT_EQ(e.errors().size(), 1u);
    EXPECT_EQ(e.errors()[0].pointer, "/model/robot");
    EXPECT_NE(e.errors()[0].message.find("irb140"), std::string::npos);
  }
  EXPECT_EQ(optrack::api::resolve_robot_json(json("irb140")).dof(), 6);
  EXPECT_EQ(optrack::api::resolve_robot_json(json::parse(kPlanarArm)).dof(), 2);
  try {
    optrack::api::resolve_robot_json(json(42));
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.errors()[0].pointer, "/model/robot");
  }
  try {
    optrack::api::resolve_robot_json(json("nope"), "/robot");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.errors()[0].pointer, "/robot");
  }
}

TEST(PayloadJson, ParsesRoundTripsAndReportsPointers) {
  const Payload p = optrack::api::parse_payload_json(
      json::parse(R"({"mass_kg": 2.0, "com_m": [0, 0, 0.05]})"), "/model/payload");
  EXPECT_EQ(p.mass_kg, 2.0);
  EXPECT_EQ(p.com_m, Eigen::Vector3d(0, 0, 0.05));
  EXPECT_TRUE(p.inertia_kg_m2.isZero(0.0));
  const Payload back =
      optrack::api::parse_payload_json(optrack::api::payload_to_json(p), "/model/payload");
  EXPECT_EQ(back.mass_kg, p.mass_kg);
  EXPECT_EQ(back.com_m, p.com_m);
  try {
    optrack::api::parse_payload_json(
        json::parse(R"({"mass_kg": -2.0, "com_m": [0, 0], "inertia_kg_m2": {"ixx": 1}})"),
        "/model/payload");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_TRUE(has_pointer(e, "/model/payload/mass_kg")) << e.what();
    EXPECT_TRUE(has_pointer(e, "/model/payload/com_m")) << e.what();
    EXPECT_TRUE(has_pointer(e, "/model/payload/inertia_kg_m2/iyy")) << e.what();
  }
}

// --- (f) payload on the IRB140 -------------------------------------------------------------

TEST(BuiltinIrb140, PayloadAddsItsStaticMoment) {
  // q = 0: tool0 z is base +x, so a payload at tool (0, 0, d) hangs at x = 0.515 + d,
  // z = 0.712; it adds -m g (x - x_joint) on joints 2, 3, 5 (axes +y) and nothing elsewhere.
  const RobotDescription r = optrack::api::builtin_robot("irb140");
  Payload p;
  p.mass_kg = 4.0;
  p.com_m = Eigen::Vector3d(0.0, 0.0, 0.12);
  const RigidBodyModel bare(r), loaded(r, p);
  const Eigen::VectorXd dg = loaded.gravity_torque(Eigen::VectorXd::Zero(6)) -
                             bare.gravity_torque(Eigen::VectorXd::Zero(6));
  const double x = 0.515 + 0.12, mg = 4.0 * 9.81;
  const double expected[6] = {0.0, -mg * (x - 0.070), -mg * (x - 0.070),
                              0.0, -mg * (x - 0.450), 0.0};
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(dg[i], expected[i], 1e-12) << "joint " << i + 1;
}

}  // namespace

// --- the problem's rigid-body model options (problem_json.cpp) ---
namespace problem_model {

using optrack::api::ValidationError;
using optrack::engine::RigidBodyModel;
using optrack::engine::RobotDescription;

nlohmann::json irb140_body() {
  nlohmann::json q = nlohmann::json::array();
  for (int k = 0; k < 5; ++k) q.push_back({0.1 * k, 0.3, 0.2, 0.0, 0.8, 0.0});
  return {{"q", q}, {"model", {{"robot", "irb140"}}}};
}

TEST(ProblemModel, ArmatureDefaultsToTheSimulatedRobotsLinkInertia) {
  const auto p = optrack::api::parse_problem(irb140_body());
  const auto& rb = dynamic_cast<const RigidBodyModel&>(*p.problem.model);
  EXPECT_EQ(rb.options().armature, optrack::engine::ArmatureModel::kLinkInertia);
  auto body = irb140_body();
  body["model"]["armature"] = "reflected_rotor";
  const auto r = optrack::api::parse_problem(body);
  EXPECT_EQ(dynamic_cast<const RigidBodyModel&>(*r.problem.model).options().armature,
            optrack::engine::ArmatureModel::kReflectedRotor);
  body["model"]["armature"] = "motor";
  try {
    (void)optrack::api::parse_problem(body);
    FAIL() << "accepted armature 'motor'";
  } catch (const ValidationError& e) {
    ASSERT_EQ(e.errors().size(), 1u);
    EXPECT_EQ(e.errors()[0].pointer, "/model/armature");
  }
}

TEST(ProblemModel, ScalesAloneMeanTheRobotsOwnLimitsScaled) {
  auto body = irb140_body();
  body["limits"] = {{"velocity_scale", 0.3}};
  const auto p = optrack::api::parse_problem(body);
  const RobotDescription irb = optrack::api::builtin_robot("irb140");
  ASSERT_TRUE(p.problem.limits.velocity.has_value());
  ASSERT_TRUE(p.problem.limits.torque_max.has_value());
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ((*p.problem.limits.velocity)[i], irb.joints[static_cast<std::size_t>(i)].limits.velocity);
  }
  EXPECT_EQ(p.problem.limits.velocity_scale, 0.3);
  body["limits"] = {{"velocity_scale", 1.5}};
  EXPECT_THROW((void)optrack::api::parse_problem(body), ValidationError);
}

TEST(ProblemLimits, MagnitudesBeyond1e15AreRefusedWithTheirPointer) {
  // docs/formats.md §2.3: a limit is at most 1e15 in magnitude; a larger one is a 422 naming
  // the entry. Up to the bound a large value stands for "no limit on this joint" and is solved
  // exactly (T = sqrt(2 (a + b) / (a b)) for a unit move of unit inertia).
  const auto body = [](const std::string& limits) {
    return nlohmann::json::parse(R"({"q": [[0], [0.25], [0.5], [0.75], [1]],
                                      "model": {"inertia": [[1]]}, "limits": )" +
                                 limits + "}");
  };
  const std::pair<std::string, std::string> refused[] = {
      {R"({"torque_min": [-1], "torque_max": [1e30]})", "/limits/torque_max/0"},
      {R"({"torque_min": [-1e16], "torque_max": [1]})", "/limits/torque_min/0"},
      {R"({"torque_min": [-1], "torque_max": [1.7976931348623157e308]})", "/limits/torque_max/0"},
      {R"({"velocity": [2e15]})", "/limits/velocity/0"},
      {R"({"acceleration": [1e300]})", "/limits/acceleration/0"},
  };
  for (const auto& [limits, pointer] : refused) {
    try {
      (void)optrack::api::parse_problem(body(limits));
      ADD_FAILURE() << "accepted " << limits;
    } catch (const ValidationError& e) {
      ASSERT_EQ(e.errors().size(), 1u) << e.what();
      EXPECT_EQ(e.errors()[0].pointer, pointer);
      EXPECT_NE(e.errors()[0].message.find("1e15"), std::string::npos) << e.errors()[0].message;
    }
  }
  for (const double big : {1e3, 1e15}) {
    char limits[96];
    std::snprintf(limits, sizeof limits, R"({"torque_min": [-1], "torque_max": [%.17g]})", big);
    const auto parsed = optrack::api::parse_problem(body(limits));
    const auto out = optrack::api::solve_request(parsed);
    ASSERT_EQ(out.result.status, optrack::engine::SolveStatus::kOptimal) << out.result.message;
    EXPECT_NEAR(out.result.traverse_time_s / std::sqrt(2.0 * (big + 1.0) / big), 1.0, 1e-6);
  }
  const auto at_bound = optrack::api::parse_problem(
      body(R"({"torque_min": [-1e15], "torque_max": [1e15], "velocity": [1e15]})"));
  EXPECT_EQ((*at_bound.problem.limits.torque_min)[0], -1e15);
}

}  // namespace problem_model

namespace {

// The problem as solved re-parses to the same model: a body with "model": {} (the built-in
// IRB140 by default) must come back naming its robot, or `optrack track --plan` and tracking
// sessions could not read the plan (regression).
TEST(ProblemJson, SolvedProblemWithDefaultModelParsesAgain) {
  for (const nlohmann::json& model : {nlohmann::json::object(), nlohmann::json(nullptr)}) {
    nlohmann::json q = nlohmann::json::array();
    for (int i = 0; i < 20; ++i) {
      const double s = i / 19.0;
      q.push_back({0.2 * s, 0.1 * s, -0.1 * s, 0.3 * s, 0.2 * s, 0.4 * s});
    }
    nlohmann::json request{{"name", "default model"}, {"q", q}};
    if (!model.is_null()) request["model"] = model;
    const auto parsed = optrack::api::parse_problem(request);
    ASSERT_EQ(parsed.model_kind, "rigid_body");
    const auto out = optrack::api::solve_request(parsed);
    ASSERT_EQ(out.result.status, optrack::engine::SolveStatus::kOptimal) << out.result.message;
    const nlohmann::json solved = out.full(request, parsed).at("problem");
    EXPECT_EQ(solved["model"]["robot"], parsed.robot_name) << solved["model"].dump();
    const auto again = optrack::api::parse_problem(solved);
    EXPECT_EQ(again.model_kind, "rigid_body");
    EXPECT_EQ(again.robot_name, parsed.robot_name);
  }
}

}  // namespace
