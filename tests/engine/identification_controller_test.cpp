// The identification controller's pieces (damped least squares, inverse kinematics, tool-load
// compensation, smoothing) and the controller itself against a synthetic plant — no Bullet:
// an ideal position-controlled robot and a straight, springy bar with Coulomb friction.
#include "optrack/engine/identification.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "optrack/api/robot_json.hpp"

namespace {

using namespace optrack::engine;

constexpr double kDeg = std::numbers::pi / 180.0;

RigidBodyModel irb140() { return RigidBodyModel(optrack::api::builtin_robot("irb140")); }

TEST(DampedLeastSquares, ExactAwayFromSingularities) {
  const RigidBodyModel m = irb140();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd q(6);
    q << u(rng), 0.3 * u(rng), 0.3 * u(rng), u(rng), 1.0 + 0.3 * u(rng), u(rng);
    const Jacobian j = m.jacobian(q);
    Twist t;
    for (int i = 0; i < 6; ++i) t[i] = 0.1 * u(rng);
    const Eigen::VectorXd qd = damped_least_squares(j, t);
    EXPECT_LT((j * qd - t).norm(), 1e-9);
  }
}

TEST(DampedLeastSquares, BoundedAtTheWristSingularity) {
  const RigidBodyModel m = irb140();
  Eigen::VectorXd q(6);
  q << 0.2, 0.3, 0.2, 0.4, 0.0, -0.3;  // q5 = 0: axes 4 and 6 aligned
  Twist t = Twist::Zero();
  t[4] = 0.1;  // a rotation the wrist cannot produce here
  const Eigen::VectorXd qd = damped_least_squares(m.jacobian(q), t);
  EXPECT_TRUE(qd.allFinite());
  EXPECT_LT(qd.norm(), 50.0);
}

TEST(InverseKinematics, RecoversRandomPoses) {
  const RigidBodyModel m = irb140();
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.translation() = Eigen::Vector3d(0.06, 0.0, 0.144);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd q(6);
    q << u(rng), 0.4 * u(rng), 0.4 * u(rng), u(rng), 1.0 + 0.4 * u(rng), u(rng);
    const Eigen::Isometry3d target = m.tool_pose(q) * offset;
    Eigen::VectorXd seed = q;
    for (int i = 0; i < 6; ++i) seed[i] += 0.15 * u(rng);
    const IkResult r = inverse_kinematics(m, offset, target, seed);
    ASSERT_TRUE(r.converged) << "trial " << trial;
    const Eigen::Isometry3d got = m.tool_pose(r.q) * offset;
    EXPECT_LT((got.translation() - target.translation()).norm(), 1e-9);
    EXPECT_LT((got.linear() - target.linear()).norm(), 1e-8);
  }
}

TEST(ToolLoadCompensation, RemovesWeightAndBias) {
  const Eigen::Vector3d g(0, 0, -9.81);
  const double mass = 0.37;
  const Eigen::Vector3d com(0.03, -0.01, 0.08);  // sensor frame
  Wrench bias;
  bias.force_N = Eigen::Vector3d(0.1, -0.05, 0.2);
  bias.torque_N_m = Eigen::Vector3d(0.004, 0.001, -0.002);
  const auto reading = [&](const Eigen::Matrix3d& r, const Eigen::Vector3d& contact) {
    const Eigen::Vector3d fw = r.transpose() * (mass * g);
    Wrench w;
    w.force_N = fw + bias.force_N + contact;
    w.torque_N_m = com.cross(fw) + bias.torque_N_m;
    return w;
  };
  // Sensor z pointing down, as in the identification.
  const Eigen::Matrix3d r0 = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const ToolLoadCompensation c(reading(r0, Eigen::Vector3d::Zero()), r0, g);
  EXPECT_NEAR(c.mass_kg(), mass, 0.03);  // the bias along gravity is mistaken for mass
  // At the measured orientation, and turned about gravity (what the controller does), the
  // compensation is exact; the contact force comes through untouched.
  for (const double yaw : {0.0, 0.7, -2.0}) {
    const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * r0;
    const Eigen::Vector3d contact(3.0, -1.0, 2.0);
    const Wrench out = c.compensate(reading(r, contact), r);
    EXPECT_LT((out.force_N - contact).norm(), 1e-9) << yaw;
    EXPECT_LT(out.torque_N_m.norm(), 1e-9) << yaw;
  }
}

TEST(SmoothSamples, KeepsStraightLinesAndEndsAndReducesNoise) {
  const int n = 200;
  Eigen::MatrixXd x(n, 2);
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 1e-3);
  for (int i = 0; i < n; ++i) {
    x(i, 0) = 0.01 * i - 0.3;
    x(i, 1) = 0.5 + noise(rng);
  }
  const Eigen::MatrixXd s = smooth_samples(x, 5);
  EXPECT_LT((s.col(0) - x.col(0)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(s(0, 1), x(0, 1));
  EXPECT_EQ(s(n - 1, 1), x(n - 1, 1));
  const double before = (x.col(1).array() - 0.5).matrix().segment(10, n - 20).norm();
  const double after = (s.col(1).array() - 0.5).matrix().segment(10, n - 20).norm();
  EXPECT_LT(after, 0.5 * before);
}

// --- the controller against a synthetic plant ----------------------------------------------

// A straight bar along +y at (x_bar, z_bar) from y0 to y1, radius 10 mm; the probe's stick
// (radius 4 mm, vertical through the TCP) presses against its -x side, its foot (top 10 mm
// below the TCP) against its underside. Contacts are linear springs with Coulomb friction
// against the TCP's motion. The robot follows its references exactly.
struct SyntheticBar {
  double x_bar = 0.53, z_bar = 0.35, y0 = -0.08, y1 = 0.04;
  double k_side = 1.5e4, k_under = 3e4, mu = 0.2;
};

struct SyntheticRun {
  IdentificationStatus status;
  int slide_samples = 0;
  double mean_normal = 0.0, mean_vertical = 0.0;
  double max_orientation_error = 0.0;  // arm vs +x (the bar's inward normal), while sliding
  double y_reached = 0.0;
};

SyntheticRun run_synthetic(const SyntheticBar& bar, double slide_sign) {
  const RigidBodyModel model = irb140();
  IdentificationOptions o;
  o.sensor_in_tool.translation() = Eigen::Vector3d(0, 0, 0.02);
  o.tcp_in_tool.translation() = Eigen::Vector3d(0.06, 0, 0.144);
  o.stick_radius_m = 0.004;
  o.search_direction = Eigen::Vector3d::UnitX();
  o.slide_direction = Eigen::Vector3d(0, slide_sign, 0);
  // The synthetic contact is softer than the sim's servo + contact; the sim's defaults
  // would be too slow here, so scale the gains to the same crossover (k kp ~ 12 /s).
  o.normal = {8e-4, 3e-3};
  o.vertical = {4e-4, 1.5e-3};
  // This plant has no static friction, so the forces can settle before the slide (the
  // default slides at once: in the simulation static friction makes them hunt at rest).
  o.settle_time_s = 0.3;
  o.settle_tolerance = 0.05;
  // Start: TCP 8 mm from touching, foot 2 mm under the bar, arm along +x, flange down.
  Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
  start.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const double y_start = slide_sign > 0 ? bar.y0 + 0.001 : bar.y1 - 0.001;
  start.translation() = Eigen::Vector3d(bar.x_bar - 0.014 - 0.008, y_start, bar.z_bar - 0.002);
  Eigen::VectorXd seed(6);
  seed << 0.0, 0.3, 0.3, 0.0, std::numbers::pi / 2 - 0.6, std::numbers::pi;
  const IkResult ik = inverse_kinematics(model, o.tcp_in_tool, start, seed);
  EXPECT_TRUE(ik.converged);
  IdentificationController ctl(model, o);
  const double mass = 0.37;
  const Eigen::Vector3d com(0.03, 0.0, 0.06);  // tool side, sensor frame
  const Eigen::Vector3d g(0, 0, -9.81);
  Eigen::VectorXd q = ik.q;
  Eigen::Vector3d p_prev = (model.tool_pose(q) * o.tcp_in_tool).translation();
  Eigen::Matrix3d r_prev = (model.tool_pose(q) * o.tcp_in_tool).linear();
  Wrench reading;  // one sample of delay
  SyntheticRun out;
  for (int k = 0; k < 40000 && !ctl.done(); ++k) {
    const IdentificationCommand& cmd = ctl.update(q, reading, false);
    if (ctl.telemetry().log_sample) {
      ++out.slide_samples;
      const Eigen::Vector3d arm = ctl.telemetry().tcp.linear().col(0);
      if (ctl.telemetry().slid_m > 0.005) {
        out.max_orientation_error = std::max(out.max_orientation_error, std::atan2(std::abs(arm.y()), arm.x()));
      }
    }
    // Ideal servo: the reference at the end of the period.
    q = cmd.q_ref + cmd.qd_ref * o.period_s;
    const Eigen::Isometry3d tool = model.tool_pose(q);
    const Eigen::Isometry3d tcp = tool * o.tcp_in_tool;
    const Eigen::Vector3d p = tcp.translation();
    const Eigen::Vector3d v = (p - p_prev) / o.period_s;
    const Eigen::AngleAxisd dr(tcp.linear() * r_prev.transpose());
    const Eigen::Vector3d w = dr.angle() * dr.axis() / o.period_s;
    p_prev = p;
    r_prev = tcp.linear();
    const bool along = p.y() >= bar.y0 && p.y() <= bar.y1;
    const double side = p.x() + 0.014 - bar.x_bar;               // penetration into the bar's side
    const double under = (p.z() - 0.010) - (bar.z_bar - 0.010);  // foot top into the underside
    double n_side = 0.0, n_under = 0.0;
    if (along && side > 0.0 && std::abs(p.z() - bar.z_bar) < 0.02) n_side = bar.k_side * side;
    if (along && under > 0.0 && std::abs(p.x() + 0.014 - bar.x_bar) < 0.02) n_under = bar.k_under * under;
    // Contact points: the stick's side facing the bar, and the foot under the bar's axis;
    // Coulomb friction against each point's sliding velocity (in the contact plane).
    const Eigen::Vector3d p_side = p + Eigen::Vector3d(0.004, 0.0, 0.0);
    const Eigen::Vector3d p_under(bar.x_bar, p.y(), bar.z_bar - 0.010);
    const auto friction = [&](const Eigen::Vector3d& at, const Eigen::Vector3d& normal, double load) {
      Eigen::Vector3d slip = v + w.cross(at - p);
      slip -= slip.dot(normal) * normal;
      // Regularised below 1 mm/s: the kinematic plant never sticks, and sign-only Coulomb
      // friction would add a full mu N to the reading for any creep of the force loops.
      const double sl = slip.norm();
      return sl > 1e-9 ? Eigen::Vector3d(-bar.mu * load * std::tanh(sl / 1e-3) * slip / sl) : Eigen::Vector3d::Zero();
    };
    const Eigen::Vector3d f_side = -n_side * Eigen::Vector3d::UnitX() + friction(p_side, Eigen::Vector3d::UnitX(), n_side);
    const Eigen::Vector3d f_under = -n_under * Eigen::Vector3d::UnitZ() + friction(p_under, Eigen::Vector3d::UnitZ(), n_under);
    if (ctl.telemetry().log_sample) {
      out.mean_normal += n_side;
      out.mean_vertical += n_under;
    }
    // The sensor (sensor frame, about its origin): contacts + tool weight, no noise.
    const Eigen::Matrix3d rs = tool.linear() * o.sensor_in_tool.linear();
    const Eigen::Vector3d os = tool * o.sensor_in_tool.translation();
    const Eigen::Vector3d fw = mass * g;
    reading.force_N = rs.transpose() * (f_side + f_under + fw);
    reading.torque_N_m = rs.transpose() * ((p_side - os).cross(f_side) + (p_under - os).cross(f_under)) +
                         com.cross(rs.transpose() * fw);
    out.y_reached = p.y();
  }
  out.status = ctl.status();
  if (out.slide_samples > 0) {
    out.mean_normal /= out.slide_samples;
    out.mean_vertical /= out.slide_samples;
  }
  return out;
}

TEST(IdentificationController, SlidesAlongABarToItsEndAtTheCommandedForces) {
  for (const double sign : {1.0, -1.0}) {
    SCOPED_TRACE(sign > 0 ? "towards +y" : "towards -y");
    const SyntheticBar bar;
    const SyntheticRun r = run_synthetic(bar, sign);
    EXPECT_EQ(r.status, IdentificationStatus::kCompleted);
    // 0.12 m at 0.02 m/s is 6 s = 1500 periods; the ramp and the end make it a little more.
    EXPECT_GT(r.slide_samples, 1400);
    EXPECT_NEAR(r.mean_normal, 10.0, 0.5);
    EXPECT_NEAR(r.mean_vertical, 5.0, 0.5);
    EXPECT_LT(r.max_orientation_error, 0.5 * kDeg);
    // It stopped at the end it was sent to.
    if (sign > 0) {
      EXPECT_NEAR(r.y_reached, bar.y1, 0.01);
    } else {
      EXPECT_NEAR(r.y_reached, bar.y0, 0.01);
    }
  }
}

TEST(IdentificationController, RejectsBadOptions) {
  IdentificationOptions o;
  o.speed_m_s = 0.0;
  EXPECT_THROW(IdentificationController(irb140(), o), std::invalid_argument);
  o.speed_m_s = 0.07;
  EXPECT_THROW(IdentificationController(irb140(), o), std::invalid_argument);
  o = IdentificationOptions{};
  o.search_direction.setZero();
  EXPECT_THROW(IdentificationController(irb140(), o), std::invalid_argument);
}

}  // namespace
