#include "optrack/engine/robot.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

namespace {

using optrack::engine::ArmatureModel;
using optrack::engine::Jacobian;
using optrack::engine::JointDescription;
using optrack::engine::Payload;
using optrack::engine::RigidBodyModel;
using optrack::engine::RigidBodyModelOptions;
using optrack::engine::RobotDescription;
using optrack::engine::TorqueCoefficients;

constexpr double kG = 9.81;

double uniform(std::mt19937& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

Eigen::VectorXd random_vector(std::mt19937& rng, int n, double lo, double hi) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = uniform(rng, lo, hi);
  return v;
}

Eigen::Vector3d random_unit(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  Eigen::Vector3d v(normal(rng), normal(rng), normal(rng));
  return v.normalized();
}

// A random physically valid inertia tensor about the com: a random box, randomly rotated.
Eigen::Matrix3d random_inertia(std::mt19937& rng, double mass) {
  const double a = uniform(rng, 0.02, 0.3), b = uniform(rng, 0.02, 0.3),
               c = uniform(rng, 0.02, 0.3);
  const Eigen::Vector3d principal(mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0,
                                  mass * (a * a + b * b) / 12.0);
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(uniform(rng, 0.0, 2.0 * std::numbers::pi), random_unit(rng))
          .toRotationMatrix();
  Eigen::Matrix3d i = r * principal.asDiagonal() * r.transpose();
  return 0.5 * (i + i.transpose());  // exactly symmetric
}

// Planar 2R arm with point masses m1, m2 at the ends of links of length l1, l2. With
// `tilted`, the base frame of joint 1 is rolled by +90 deg so the arm moves in the base x-z
// plane (axis along base -y) and gravity is -z; otherwise it moves in the x-y plane with
// gravity -y. Both are the textbook planar arm with gravity along the plane's "down".
RobotDescription planar_arm(double l1, double l2, double m1, double m2, bool tilted) {
  RobotDescription r;
  r.name = tilted ? "planar2-tilted" : "planar2";
  r.gravity_m_s2 = tilted ? Eigen::Vector3d(0, 0, -kG) : Eigen::Vector3d(0, -kG, 0);
  JointDescription j1;
  j1.name = "shoulder";
  j1.axis = Eigen::Vector3d::UnitZ();
  if (tilted) j1.origin.rpy_rad = Eigen::Vector3d(std::numbers::pi / 2.0, 0.0, 0.0);
  j1.link.mass_kg = m1;
  j1.link.com_m = Eigen::Vector3d(l1, 0, 0);
  JointDescription j2;
  j2.name = "elbow";
  j2.axis = Eigen::Vector3d::UnitZ();
  j2.origin.xyz_m = Eigen::Vector3d(l1, 0, 0);
  j2.link.mass_kg = m2;
  j2.link.com_m = Eigen::Vector3d(l2, 0, 0);
  r.joints = {j1, j2};
  r.tool.xyz_m = Eigen::Vector3d(l2, 0, 0);
  return r;
}

// Textbook closed form of the planar 2R arm with point masses (e.g. Spong, Hutchinson,
// Vidyasagar, "Robot Modeling and Control", §7.4 with point masses; Craig §6.7).
struct PlanarClosedForm {
  double l1, l2, m1, m2;
  Eigen::Matrix2d mass(const Eigen::Vector2d& q) const {
    const double c2 = std::cos(q[1]);
    Eigen::Matrix2d m;
    m(0, 0) = m1 * l1 * l1 + m2 * (l1 * l1 + 2.0 * l1 * l2 * c2 + l2 * l2);
    m(0, 1) = m2 * (l1 * l2 * c2 + l2 * l2);
    m(1, 0) = m(0, 1);
    m(1, 1) = m2 * l2 * l2;
    return m;
  }
  Eigen::Vector2d coriolis(const Eigen::Vector2d& q, const Eigen::Vector2d& qd) const {
    const double h = m2 * l1 * l2 * std::sin(q[1]);
    return {-h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]), h * qd[0] * qd[0]};
  }
  Eigen::Vector2d gravity(const Eigen::Vector2d& q) const {
    const double c1 = std::cos(q[0]), c12 = std::cos(q[0] + q[1]);
    return {(m1 + m2) * kG * l1 * c1 + m2 * kG * l2 * c12, m2 * kG * l2 * c12};
  }
};

// A random spatial chain: random origins, rpy, axes, full inertia tensors, friction,
// armature and a tool offset, so that no term of the recursion is trivially zero.
RobotDescription random_robot(std::mt19937& rng, int n) {
  RobotDescription r;
  r.name = "random";
  r.gravity_m_s2 = Eigen::Vector3d(0.3, -0.2, -kG);
  for (int i = 0; i < n; ++i) {
    JointDescription j;
    j.name = "j";  // (not "j" + to_string: GCC 12 -Wrestrict false positive at -O3)
    j.name += std::to_string(i);
    j.origin.xyz_m =
        Eigen::Vector3d(uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4));
    j.origin.rpy_rad =
        Eigen::Vector3d(uniform(rng, -3, 3), uniform(rng, -1.5, 1.5), uniform(rng, -3, 3));
    j.axis = random_unit(rng);
    j.friction.viscous = uniform(rng, 0.0, 3.0);
    j.friction.coulomb = uniform(rng, 0.0, 5.0);
    j.armature_kg_m2 = uniform(rng, 0.0, 0.5);
    j.link.mass_kg = uniform(rng, 0.5, 20.0);
    j.link.com_m =
        Eigen::Vector3d(uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2));
    j.link.inertia_kg_m2 = random_inertia(rng, j.link.mass_kg);
    r.joints.push_back(j);
  }
  r.tool.xyz_m = Eigen::Vector3d(0.05, -0.02, 0.12);
  r.tool.rpy_rad = Eigen::Vector3d(0.3, -0.7, 1.1);
  return r;
}

double sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

// --- (a) planar 2R arm against the closed form -------------------------------------------

class PlanarArm : public ::testing::TestWithParam<bool> {};

TEST_P(PlanarArm, MatchesTextbookClosedForm) {
  std::mt19937 rng(20240611);
  double worst_m = 0.0, worst_c = 0.0, worst_g = 0.0, worst_id = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    const PlanarClosedForm cf{uniform(rng, 0.2, 1.2), uniform(rng, 0.2, 1.2),
                              uniform(rng, 0.5, 10.0), uniform(rng, 0.5, 10.0)};
    const RigidBodyModel model(planar_arm(cf.l1, cf.l2, cf.m1, cf.m2, GetParam()));
    const Eigen::Vector2d q = random_vector(rng, 2, -std::numbers::pi, std::numbers::pi);
    const Eigen::Vector2d qd = random_vector(rng, 2, -3.0, 3.0);
    const Eigen::Vector2d qdd = random_vector(rng, 2, -10.0, 10.0);
    const Eigen::Vector2d tau_cf = cf.mass(q) * qdd + cf.coriolis(q, qd) + cf.gravity(q);
    worst_m = std::max(worst_m, (model.mass_matrix(q) - cf.mass(q)).cwiseAbs().maxCoeff());
    worst_c = std::max(worst_c,
                       (model.coriolis_torque(q, qd) - cf.coriolis(q, qd)).cwiseAbs().maxCoeff());
    worst_g = std::max(worst_g, (model.gravity_torque(q) - cf.gravity(q)).cwiseAbs().maxCoeff());
    worst_id =
        std::max(worst_id, (model.inverse_dynamics(q, qd, qdd) - tau_cf).cwiseAbs().maxCoeff());
  }
  RecordProperty("max_err_M", std::to_string(worst_m));
  std::printf("planar 2R (%s): max |err| M %.3g, C qd %.3g, g %.3g, ID %.3g\n",
              GetParam() ? "tilted" : "flat", worst_m, worst_c, worst_g, worst_id);
  EXPECT_LT(worst_m, 1e-10);
  EXPECT_LT(worst_c, 1e-10);
  EXPECT_LT(worst_g, 1e-10);
  EXPECT_LT(worst_id, 1e-10);
}

TEST_P(PlanarArm, FrictionAndArmatureAddedPerJoint) {
  std::mt19937 rng(7);
  const PlanarClosedForm cf{0.7, 0.5, 3.0, 2.0};
  RobotDescription d = planar_arm(cf.l1, cf.l2, cf.m1, cf.m2, GetParam());
  const Eigen::Vector2d fv(1.5, 0.7), fc(4.0, 2.5), jm(0.3, 0.1);
  for (int i = 0; i < 2; ++i) {
    d.joints[i].friction.viscous = fv[i];
    d.joints[i].friction.coulomb = fc[i];
    d.joints[i].armature_kg_m2 = jm[i];
  }
  const RigidBodyModel model(d);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector2d q = random_vector(rng, 2, -3.0, 3.0);
    Eigen::Vector2d qd = random_vector(rng, 2, -3.0, 3.0);
    if (trial % 5 == 0) qd[trial % 2] = 0.0;  // sign(0) = 0: no Coulomb torque at rest
    const Eigen::Vector2d qdd = random_vector(rng, 2, -10.0, 10.0);
    Eigen::Vector2d expected = cf.mass(q) * qdd + cf.coriolis(q, qd) + cf.gravity(q);
    for (int i = 0; i < 2; ++i) expected[i] += fv[i] * qd[i] + fc[i] * sign(qd[i]) + jm[i] * qdd[i];
    EXPECT_LT((model.inverse_dynamics(q, qd, qdd) - expected).cwiseAbs().maxCoeff(), 1e-10);
    Eigen::Matrix2d m = cf.mass(q);
    m.diagonal() += jm;
    EXPECT_LT((model.mass_matrix(q) - m).cwiseAbs().maxCoeff(), 1e-10);
  }
}

// ArmatureModel::kLinkInertia: J_m as link inertia about the joint axis. On the planar arm
// (parallel axes) the rotor of joint 2 also turns with joint 1, so M = M_cf +
// [[J1 + J2, J2], [J2, J2]], and C qd is unchanged (w stays parallel to the axes: no
// gyroscopic term). Gravity is the same as with kReflectedRotor.
TEST_P(PlanarArm, ArmatureAsLinkInertiaCouplesParallelJoints) {
  std::mt19937 rng(9);
  const PlanarClosedForm cf{0.7, 0.5, 3.0, 2.0};
  RobotDescription d = planar_arm(cf.l1, cf.l2, cf.m1, cf.m2, GetParam());
  const Eigen::Vector2d jm(0.3, 0.1);
  for (int i = 0; i < 2; ++i) d.joints[i].armature_kg_m2 = jm[i];
  const RigidBodyModel link(d, {}, RigidBodyModelOptions{ArmatureModel::kLinkInertia});
  const RigidBodyModel reflected(d);
  EXPECT_EQ(reflected.options().armature, ArmatureModel::kReflectedRotor);
  EXPECT_EQ(link.options().armature, ArmatureModel::kLinkInertia);
  Eigen::Matrix2d extra;
  extra << jm[0] + jm[1], jm[1], jm[1], jm[1];
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector2d q = random_vector(rng, 2, -3.0, 3.0);
    const Eigen::Vector2d qd = random_vector(rng, 2, -3.0, 3.0);
    const Eigen::Vector2d qdd = random_vector(rng, 2, -10.0, 10.0);
    const Eigen::Matrix2d m = cf.mass(q) + extra;
    EXPECT_LT((link.mass_matrix(q) - m).cwiseAbs().maxCoeff(), 1e-10);
    const Eigen::Vector2d expected = m * qdd + cf.coriolis(q, qd) + cf.gravity(q);
    EXPECT_LT((link.inverse_dynamics(q, qd, qdd) - expected).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT((link.gravity_torque(q) - reflected.gravity_torque(q)).cwiseAbs().maxCoeff(), 1e-12);
  }
}

INSTANTIATE_TEST_SUITE_P(FlatAndTilted, PlanarArm, ::testing::Values(false, true));

// --- (b) path coefficients consistent with inverse dynamics ------------------------------

TEST(RigidBodyModel, PathCoefficientsReproduceInverseDynamics) {
  std::mt19937 rng(11);
  double worst = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + trial % 7;
    Payload payload;
    payload.mass_kg = uniform(rng, 0.0, 5.0);
    payload.com_m = Eigen::Vector3d(0.01, -0.03, 0.08);
    payload.inertia_kg_m2 = random_inertia(rng, payload.mass_kg);
    // Both armature models (odd trials: J_m as link inertia, with its gyroscopic terms).
    const RigidBodyModel model(random_robot(rng, n), payload,
                               RigidBodyModelOptions{trial % 2 == 1 ? ArmatureModel::kLinkInertia
                                                                    : ArmatureModel::kReflectedRotor});
    const Eigen::VectorXd f = random_vector(rng, n, -3.0, 3.0);
    Eigen::VectorXd fp = random_vector(rng, n, -2.0, 2.0);
    if (trial % 3 == 0) fp[trial % n] = 0.0;  // a joint at rest along the path
    const Eigen::VectorXd fpp = random_vector(rng, n, -5.0, 5.0);
    TorqueCoefficients k;
    model.path_coefficients(f, fp, fpp, k);
    for (int rep = 0; rep < 5; ++rep) {
      const double sdot = uniform(rng, 0.01, 3.0);  // the coefficients assume sdot > 0
      const double sddot = uniform(rng, -5.0, 5.0);
      const Eigen::VectorXd qd = fp * sdot;
      const Eigen::VectorXd qdd = fp * sddot + fpp * sdot * sdot;
      const Eigen::VectorXd tau = model.inverse_dynamics(f, qd, qdd);
      const Eigen::VectorXd tau_path = k.a * sddot + k.b * sdot * sdot + k.c + k.d * sdot;
      worst = std::max(worst,
                       (tau - tau_path).cwiseAbs().maxCoeff() / (1.0 + tau.cwiseAbs().maxCoeff()));
    }
  }
  std::printf("path coefficients vs ID: max relative error %.3g\n", worst);
  EXPECT_LT(worst, 1e-12);
}

TEST(RigidBodyModel, PathCoefficientsFollowTheirDefinitions) {
  // a = M f', d = Fv f', c = g + Fc sign(f') checked against the other public functions.
  std::mt19937 rng(12);
  const int n = 6;
  const RigidBodyModel model(random_robot(rng, n));
  const Eigen::VectorXd f = random_vector(rng, n, -3.0, 3.0);
  const Eigen::VectorXd fp = random_vector(rng, n, -2.0, 2.0);
  const Eigen::VectorXd fpp = random_vector(rng, n, -5.0, 5.0);
  TorqueCoefficients k;
  model.path_coefficients(f, fp, fpp, k);
  const Eigen::MatrixXd m = model.mass_matrix(f);
  EXPECT_LT((k.a - m * fp).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((k.b - m * fpp - model.coriolis_torque(f, fp)).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::VectorXd friction = model.friction_torque(fp);  // Fv f' + Fc sign(f')
  EXPECT_LT((k.c + k.d - model.gravity_torque(f) - friction).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(RigidBodyModel, MassMatrixIsSymmetricPositiveDefiniteAndMatchesId) {
  std::mt19937 rng(13);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 2 + trial % 6;
    const RigidBodyModel model(random_robot(rng, n));
    const Eigen::VectorXd q = random_vector(rng, n, -3.0, 3.0);
    const Eigen::VectorXd qd = random_vector(rng, n, -2.0, 2.0);
    const Eigen::VectorXd qdd = random_vector(rng, n, -5.0, 5.0);
    const Eigen::MatrixXd m = model.mass_matrix(q);
    EXPECT_EQ((m - m.transpose()).cwiseAbs().maxCoeff(), 0.0);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(m).eigenvalues().minCoeff(), 0.0);
    const Eigen::VectorXd lhs = model.inverse_dynamics(q, qd, qdd) -
                                model.inverse_dynamics(q, qd, Eigen::VectorXd::Zero(n));
    EXPECT_LT((lhs - m * qdd).cwiseAbs().maxCoeff(), 1e-11);
  }
}

TEST(RigidBodyModel, CoriolisSatisfiesPowerBalance) {
  // Independent check of C(q, qd) on spatial chains: qd' C qd = 1/2 qd' Mdot qd (the
  // skew-symmetry of Mdot - 2C), Mdot by central differences along qd.
  std::mt19937 rng(14);
  for (int trial = 0; trial < 30; ++trial) {
    const int n = 2 + trial % 6;
    const RigidBodyModel model(random_robot(rng, n));
    const Eigen::VectorXd q = random_vector(rng, n, -3.0, 3.0);
    const Eigen::VectorXd qd = random_vector(rng, n, -2.0, 2.0);
    const double h = 1e-5;
    const Eigen::MatrixXd mdot =
        (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2.0 * h);
    const double lhs = qd.dot(model.coriolis_torque(q, qd));
    const double rhs = 0.5 * qd.dot(mdot * qd);
    // Central-difference truncation ~ h^2 |M'''| |qd|^4 ~ 1e-8 for these magnitudes.
    EXPECT_NEAR(lhs, rhs, 1e-7 * (1.0 + std::abs(rhs)));
  }
}

// --- (c) kinematics ----------------------------------------------------------------------

TEST(RigidBodyModel, JacobianMatchesFiniteDifferencesOfForwardKinematics) {
  std::mt19937 rng(15);
  double worst = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 1 + trial % 7;
    const RigidBodyModel model(random_robot(rng, n));
    const Eigen::VectorXd q = random_vector(rng, n, -3.0, 3.0);
    const Jacobian j = model.jacobian(q);
    ASSERT_EQ(j.cols(), n);
    const double h = 1e-6;
    for (int k = 0; k < n; ++k) {
      Eigen::VectorXd qp = q, qm = q;
      qp[k] += h;
      qm[k] -= h;
      const Eigen::Isometry3d tp = model.tool_pose(qp), tm = model.tool_pose(qm);
      const Eigen::Vector3d v = (tp.translation() - tm.translation()) / (2.0 * h);
      const Eigen::AngleAxisd dr(tp.linear() * tm.linear().transpose());
      const Eigen::Vector3d w = dr.axis() * dr.angle() / (2.0 * h);
      worst = std::max(worst, (v - j.block<3, 1>(0, k)).cwiseAbs().maxCoeff());
      worst = std::max(worst, (w - j.block<3, 1>(3, k)).cwiseAbs().maxCoeff());
    }
  }
  std::printf("Jacobian vs central differences (h = 1e-6): max |err| %.3g\n", worst);
  // Truncation error h^2/6 |p'''| ~ 1e-13, round-off eps/h ~ 1e-10.
  EXPECT_LT(worst, 1e-8);
}

TEST(RigidBodyModel, LinkPosesChainToToolPose) {
  std::mt19937 rng(16);
  const RobotDescription d = random_robot(rng, 5);
  const RigidBodyModel model(d);
  const Eigen::VectorXd q = random_vector(rng, 5, -3.0, 3.0);
  const auto links = model.link_poses(q);
  ASSERT_EQ(links.size(), 5u);
  // Independent composition with Eigen's own angle-axis rotation.
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 5; ++i) {
    t = t * optrack::engine::to_isometry(d.joints[i].origin) *
        Eigen::AngleAxisd(q[i], d.joints[i].axis);
    EXPECT_LT((links[i].matrix() - t.matrix()).cwiseAbs().maxCoeff(), 1e-13);
  }
  const Eigen::Isometry3d tool = t * optrack::engine::to_isometry(d.tool);
  EXPECT_LT((model.tool_pose(q).matrix() - tool.matrix()).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(Rpy, IsUrdfFixedAxisConvention) {
  // R = Rz(yaw) Ry(pitch) Rx(roll): roll alone about x, then the composed order.
  const Eigen::Matrix3d rx = optrack::engine::rpy_to_rotation({std::numbers::pi / 2, 0, 0});
  EXPECT_LT((rx * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitZ()).norm(), 1e-15);
  const Eigen::Matrix3d r = optrack::engine::rpy_to_rotation({0.1, 0.2, 0.3});
  const Eigen::Matrix3d expected = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                                    Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY()) *
                                    Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()))
                                       .toRotationMatrix();
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 1e-15);
}

// --- (f) payload -------------------------------------------------------------------------

TEST(Payload, AddsStaticTorqueOfAPointMassInTheToolFrame) {
  // Planar arm stretched along base x (q = 0), gravity -y. The tool frame is yawed by
  // +90 deg, so tool -y is link +x: a payload at tool (0, -d, 0) sits d beyond the tool
  // point along the arm and adds m g (l1 + l2 + d) and m g (l2 + d).
  const double l1 = 0.6, l2 = 0.4, d = 0.15, m = 2.0;
  RobotDescription desc = planar_arm(l1, l2, 3.0, 1.5, false);
  desc.tool.rpy_rad = Eigen::Vector3d(0, 0, std::numbers::pi / 2.0);
  Payload p;
  p.mass_kg = m;
  p.com_m = Eigen::Vector3d(0, -d, 0);
  const RigidBodyModel bare(desc), loaded(desc, p);
  const Eigen::Vector2d q = Eigen::Vector2d::Zero();
  const Eigen::VectorXd extra = loaded.gravity_torque(q) - bare.gravity_torque(q);
  EXPECT_NEAR(extra[0], m * kG * (l1 + l2 + d), 1e-12);
  EXPECT_NEAR(extra[1], m * kG * (l2 + d), 1e-12);
  // Elbow at 90 deg: the payload is straight above the elbow, no torque about it.
  const Eigen::Vector2d q2(0.0, std::numbers::pi / 2.0);
  const Eigen::VectorXd extra2 = loaded.gravity_torque(q2) - bare.gravity_torque(q2);
  EXPECT_NEAR(extra2[0], m * kG * l1, 1e-12);
  EXPECT_NEAR(extra2[1], 0.0, 1e-12);
}

TEST(Payload, EqualsAnExtraLockedJointCarryingIt) {
  // Independent check of the payload transform and inertia merge: the same body hung on an
  // extra revolute joint at the tool frame, held at q = qd = qdd = 0, must give the same
  // torques on the original joints in any dynamic state.
  std::mt19937 rng(17);
  for (int trial = 0; trial < 30; ++trial) {
    const int n = 1 + trial % 6;
    const RobotDescription d = random_robot(rng, n);
    Payload p;
    p.mass_kg = uniform(rng, 0.1, 6.0);
    p.com_m =
        Eigen::Vector3d(uniform(rng, -0.1, 0.1), uniform(rng, -0.1, 0.1), uniform(rng, 0.0, 0.2));
    p.inertia_kg_m2 = random_inertia(rng, p.mass_kg);
    RobotDescription extended = d;
    JointDescription lock;
    lock.name = "locked";
    lock.origin = d.tool;
    lock.axis = random_unit(rng);
    lock.link.mass_kg = p.mass_kg;
    lock.link.com_m = p.com_m;
    lock.link.inertia_kg_m2 = p.inertia_kg_m2;
    extended.joints.push_back(lock);
    const RigidBodyModel loaded(d, p), reference(extended);
    const Eigen::VectorXd q = random_vector(rng, n, -3.0, 3.0);
    const Eigen::VectorXd qd = random_vector(rng, n, -2.0, 2.0);
    const Eigen::VectorXd qdd = random_vector(rng, n, -5.0, 5.0);
    Eigen::VectorXd qe = Eigen::VectorXd::Zero(n + 1), qde = qe, qdde = qe;
    qe.head(n) = q;
    qde.head(n) = qd;
    qdde.head(n) = qdd;
    const Eigen::VectorXd tau = loaded.inverse_dynamics(q, qd, qdd);
    const Eigen::VectorXd tau_ref = reference.inverse_dynamics(qe, qde, qdde).head(n);
    EXPECT_LT((tau - tau_ref).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + tau.cwiseAbs().maxCoeff()));
  }
}

// --- validation and contracts ------------------------------------------------------------

std::string validation_message(const RobotDescription& d) {
  try {
    d.validate();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(RobotDescription, ValidateNamesTheField) {
  const RobotDescription ok = planar_arm(0.5, 0.5, 1.0, 1.0, false);
  EXPECT_EQ(validation_message(ok), "");
  RobotDescription d = ok;
  d.joints[1].limits.lower = 1.0;
  d.joints[1].limits.upper = 0.0;
  EXPECT_NE(validation_message(d).find("joints[1] (elbow).limits"), std::string::npos);
  d = ok;
  d.joints[0].axis = Eigen::Vector3d(0, 0, 2);
  EXPECT_NE(validation_message(d).find("joints[0] (shoulder).axis"), std::string::npos);
  d = ok;
  d.joints[0].link.inertia_kg_m2 = Eigen::Vector3d(1.0, 0.1, 0.1).asDiagonal();
  EXPECT_NE(validation_message(d).find("triangle"), std::string::npos);
  d = ok;
  d.joints[1].friction.coulomb = -1.0;
  EXPECT_NE(validation_message(d).find("friction.coulomb"), std::string::npos);
  d = ok;
  d.joints[1].name = "shoulder";
  EXPECT_NE(validation_message(d).find("duplicate"), std::string::npos);
  d = ok;
  d.joints[0].limits.velocity = 0.0;
  EXPECT_NE(validation_message(d).find("limits.velocity"), std::string::npos);
  d = ok;
  d.joints.clear();
  EXPECT_NE(validation_message(d).find("joints"), std::string::npos);
  d = ok;
  d.gravity_m_s2.x() = std::nan("");
  EXPECT_NE(validation_message(d).find("gravity_m_s2"), std::string::npos);
  Payload p;
  p.mass_kg = -1.0;
  EXPECT_THROW(RigidBodyModel(ok, p), std::invalid_argument);
}

TEST(RigidBodyModel, RejectsWrongSizes) {
  const RigidBodyModel model(planar_arm(0.5, 0.5, 1.0, 1.0, false));
  EXPECT_THROW(model.gravity_torque(Eigen::VectorXd::Zero(3)), std::invalid_argument);
  EXPECT_THROW(model.inverse_dynamics(Eigen::VectorXd::Zero(2), Eigen::VectorXd::Zero(1),
                                      Eigen::VectorXd::Zero(2)),
               std::invalid_argument);
  TorqueCoefficients k;
  EXPECT_THROW(model.path_coefficients(Eigen::VectorXd::Zero(2), Eigen::VectorXd::Zero(2),
                                       Eigen::VectorXd::Zero(5), k),
               std::invalid_argument);
}

TEST(RigidBodyModel, CloneIsIndependentAndEqual) {
  std::mt19937 rng(18);
  const RigidBodyModel model(random_robot(rng, 4));
  const auto copy = model.clone();
  const Eigen::VectorXd q = random_vector(rng, 4, -1, 1), qd = random_vector(rng, 4, -1, 1),
                        qdd = random_vector(rng, 4, -1, 1);
  EXPECT_EQ(copy->dof(), 4);
  EXPECT_EQ((copy->inverse_dynamics(q, qd, qdd) - model.inverse_dynamics(q, qd, qdd))
                .cwiseAbs()
                .maxCoeff(),
            0.0);
}

}  // namespace
