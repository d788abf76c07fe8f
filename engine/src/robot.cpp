#include "optrack/engine/robot.hpp"

#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::engine {

namespace {

constexpr int kMaxJoints = RobotDescription::kMaxJoints;
constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d k;
  k << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return k;
}

[[noreturn]] void fail(const std::string& field, const std::string& message) {
  throw std::invalid_argument(field + ": " + message);
}

void check_finite(const Eigen::Vector3d& v, const std::string& field) {
  if (!v.allFinite()) fail(field, "non-finite entry");
}

void check_inertial(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& inertia,
                    const std::string& field) {
  if (!std::isfinite(mass) || mass < 0.0) fail(field + ".mass_kg", "must be finite and >= 0");
  check_finite(com, field + ".com_m");
  if (const std::string problem = inertia_tensor_problem(inertia); !problem.empty()) {
    fail(field + ".inertia_kg_m2", problem);
  }
}

}  // namespace

// A tensor about the com is realisable by some mass distribution iff it is symmetric,
// positive semi-definite and its principal moments satisfy the triangle inequality.
std::string inertia_tensor_problem(const Eigen::Matrix3d& inertia) {
  if (!inertia.allFinite()) return "non-finite entry";
  const double scale = 1.0 + inertia.cwiseAbs().maxCoeff();
  if ((inertia - inertia.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale) {
    return "must be symmetric";
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(inertia, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d l = eig.eigenvalues();  // ascending
  // Round-off of the eigen solver is ~1e-16 * |I|; 1e-12 leaves room for tensors typed in
  // exactly at the triangle-inequality boundary (thin rods; IRB140 link_5 is 1 + 1 = 2)
  // without accepting anything physically wrong.
  const double tol = 1e-12 * scale;
  if (l(0) < -tol) return "must be positive semi-definite";
  if (l(0) + l(1) < l(2) - tol) return "principal moments violate the triangle inequality";
  return "";
}

Eigen::Matrix3d rpy_to_rotation(const Eigen::Vector3d& rpy_rad) {
  return (Eigen::AngleAxisd(rpy_rad.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy_rad.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy_rad.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Isometry3d to_isometry(const Origin& origin) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = rpy_to_rotation(origin.rpy_rad);
  t.translation() = origin.xyz_m;
  return t;
}

void RobotDescription::validate() const {
  if (name.empty()) fail("name", "must not be empty");
  check_finite(gravity_m_s2, "gravity_m_s2");
  if (joints.empty()) fail("joints", "at least one joint is required");
  if (dof() > kMaxJoints) {
    fail("joints", "at most " + std::to_string(kMaxJoints) + " joints are supported");
  }
  std::set<std::string> names;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const JointDescription& j = joints[i];
    const std::string f = "joints[" + std::to_string(i) + "] (" + j.name + ")";
    if (j.name.empty()) fail(f + ".name", "must not be empty");
    if (!names.insert(j.name).second) fail(f + ".name", "duplicate joint name");
    check_finite(j.origin.xyz_m, f + ".origin.xyz_m");
    check_finite(j.origin.rpy_rad, f + ".origin.rpy_rad");
    check_finite(j.axis, f + ".axis");
    if (std::abs(j.axis.norm() - 1.0) > 1e-9) fail(f + ".axis", "must be a unit vector");
    const JointLimits& l = j.limits;
    if (std::isnan(l.lower) || l.lower == kInf) fail(f + ".limits.lower", "must be < +inf");
    if (std::isnan(l.upper) || l.upper == -kInf) fail(f + ".limits.upper", "must be > -inf");
    if (l.lower > l.upper) fail(f + ".limits", "lower > upper");
    if (!(l.velocity > 0.0)) fail(f + ".limits.velocity", "must be > 0 (inf = none)");
    if (std::isnan(l.torque_min) || l.torque_min == kInf) {
      fail(f + ".limits.torque_min", "must be < +inf");
    }
    if (std::isnan(l.torque_max) || l.torque_max == -kInf) {
      fail(f + ".limits.torque_max", "must be > -inf");
    }
    if (l.torque_min > l.torque_max) fail(f + ".limits", "torque_min > torque_max");
    if (l.acceleration && !(*l.acceleration > 0.0)) {
      fail(f + ".limits.acceleration", "must be > 0");
    }
    if (!std::isfinite(j.friction.viscous) || j.friction.viscous < 0.0) {
      fail(f + ".friction.viscous", "must be finite and >= 0");
    }
    if (!std::isfinite(j.friction.coulomb) || j.friction.coulomb < 0.0) {
      fail(f + ".friction.coulomb", "must be finite and >= 0");
    }
    if (!std::isfinite(j.armature_kg_m2) || j.armature_kg_m2 < 0.0) {
      fail(f + ".armature_kg_m2", "must be finite and >= 0");
    }
    check_inertial(j.link.mass_kg, j.link.com_m, j.link.inertia_kg_m2, f + ".link");
  }
  check_finite(tool.xyz_m, "tool.xyz_m");
  check_finite(tool.rpy_rad, "tool.rpy_rad");
}

void Payload::validate() const { check_inertial(mass_kg, com_m, inertia_kg_m2, "payload"); }

// ---------------------------------------------------------------------------------------

struct RigidBodyModel::Rotations {
  // r[i]: rotation parent link <- link moved by joint i, at the current q (joint 0's parent
  // is the base).
  std::array<Eigen::Matrix3d, kMaxJoints> r;
};

RigidBodyModel::RigidBodyModel(RobotDescription robot, Payload payload,
                               RigidBodyModelOptions options)
    : robot_(std::move(robot)), payload_(std::move(payload)), options_(options) {
  robot_.validate();
  payload_.validate();
  if (options_.armature != ArmatureModel::kReflectedRotor &&
      options_.armature != ArmatureModel::kLinkInertia) {
    throw std::invalid_argument("options.armature: unknown ArmatureModel");
  }
  n_ = robot_.dof();
  tool_ = to_isometry(robot_.tool);
  gravity_ = robot_.gravity_m_s2;
  joints_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    const JointDescription& d = robot_.joints[i];
    JointData& j = joints_[i];
    j.p = d.origin.xyz_m;
    j.r0 = rpy_to_rotation(d.origin.rpy_rad);
    j.axis = d.axis.normalized();
    const Eigen::Matrix3d k = skew(j.axis);
    j.r0_k = j.r0 * k;
    j.r0_k2 = j.r0 * k * k;
    j.mass = d.link.mass_kg;
    j.com = d.link.com_m;
    j.inertia = d.link.inertia_kg_m2;
    j.armature = d.armature_kg_m2;
    if (options_.armature == ArmatureModel::kLinkInertia) {
      // A massless rotor of inertia J_m about the joint axis, fixed to the link (sim/scene.cpp
      // does the same). With no mass it shifts to the com unchanged, and the payload merge
      // below only moves mass terms, so adding it here is exact.
      j.inertia += d.armature_kg_m2 * j.axis * j.axis.transpose();
      j.armature = 0.0;
    }
    j.fv = d.friction.viscous;
    j.fc = d.friction.coulomb;
  }
  if (payload_.mass_kg > 0.0 || !payload_.inertia_kg_m2.isZero(0.0)) {
    // Merge the payload into the last link: move it from the tool frame to the link frame,
    // then combine about the joint centre of mass (parallel-axis theorem,
    // I_about_c = I_com + m (|d|^2 1 - d d^T), d = com - c).
    JointData& j = joints_.back();
    const Eigen::Vector3d cp = tool_ * payload_.com_m;
    const Eigen::Matrix3d ip = tool_.linear() * payload_.inertia_kg_m2 * tool_.linear().transpose();
    const double m = j.mass + payload_.mass_kg;
    const Eigen::Vector3d c =
        m > 0.0 ? ((j.mass * j.com + payload_.mass_kg * cp) / m).eval() : j.com;
    const auto shift = [](double mass, const Eigen::Vector3d& d) {
      return (mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose())).eval();
    };
    j.inertia = j.inertia + shift(j.mass, j.com - c) + ip + shift(payload_.mass_kg, cp - c);
    j.mass = m;
    j.com = c;
  }
}

bool RigidBodyModel::jumps_at_reversal(int joint) const {
  return joint >= 0 && joint < static_cast<int>(joints_.size()) && joints_[joint].fc > 0.0;
}

std::unique_ptr<TorqueModel> RigidBodyModel::clone() const {
  return std::make_unique<RigidBodyModel>(*this);
}

void RigidBodyModel::check_size(const Eigen::Ref<const Eigen::VectorXd>& v,
                                const char* what) const {
  if (v.size() != n_) {
    throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(n_) +
                                " entries, got " + std::to_string(v.size()));
  }
}

void RigidBodyModel::rotations(const double* q, Rotations& out) const {
  for (int i = 0; i < n_; ++i) {
    const JointData& j = joints_[i];
    // Rodrigues: Rot(axis, q) = I + sin q K + (1 - cos q) K^2, premultiplied by r0.
    const double s = std::sin(q[i]);
    const double c = std::cos(q[i]);
    out.r[i] = j.r0 + s * j.r0_k + (1.0 - c) * j.r0_k2;
  }
}

// Recursive Newton-Euler in link frames (Luh, Walker, Paul 1980; Craig ch. 6 with URDF-style
// frames). Gravity enters as a fictitious upward acceleration of the base, a_0 = -g.
void RigidBodyModel::rnea(const Rotations& rot, const double* qd, const double* qdd,
                          const Eigen::Vector3d& base_acc, double* tau) const {
  std::array<Eigen::Vector3d, kMaxJoints> force;   // force on link i from link i-1, frame i
  std::array<Eigen::Vector3d, kMaxJoints> moment;  // moment about origin i, frame i
  Eigen::Vector3d w = Eigen::Vector3d::Zero();     // angular velocity of the parent
  Eigen::Vector3d wd = Eigen::Vector3d::Zero();    // angular acceleration of the parent
  Eigen::Vector3d a = base_acc;                    // linear acceleration of the parent origin
  for (int i = 0; i < n_; ++i) {
    const JointData& j = joints_[i];
    const Eigen::Matrix3d& r = rot.r[i];
    // Origin i is a point of the parent at p: a_i = a_p + wd_p x p + w_p x (w_p x p).
    Eigen::Vector3d a_parent = a + wd.cross(j.p);
    if (qd != nullptr) a_parent += w.cross(w.cross(j.p));
    a.noalias() = r.transpose() * a_parent;
    Eigen::Vector3d wi = r.transpose() * w;
    Eigen::Vector3d wdi = r.transpose() * wd;
    if (qd != nullptr) {
      const Eigen::Vector3d wq = j.axis * qd[i];
      wdi += wi.cross(wq);
      wi += wq;
    }
    if (qdd != nullptr) wdi += j.axis * qdd[i];
    w = wi;
    wd = wdi;
    Eigen::Vector3d a_com = a + wd.cross(j.com);
    if (qd != nullptr) a_com += w.cross(w.cross(j.com));
    force[i] = j.mass * a_com;
    moment[i] = j.inertia * wd + j.com.cross(force[i]);
    if (qd != nullptr) moment[i] += w.cross(j.inertia * w);
  }
  for (int i = n_ - 1; i >= 0; --i) {
    if (i + 1 < n_) {
      const Eigen::Matrix3d& rc = rot.r[i + 1];
      const Eigen::Vector3d fc = rc * force[i + 1];
      force[i] += fc;
      moment[i] += rc * moment[i + 1] + joints_[i + 1].p.cross(fc);
    }
    tau[i] = joints_[i].axis.dot(moment[i]);
  }
}

Eigen::VectorXd RigidBodyModel::inverse_dynamics(const Eigen::VectorXd& q,
                                                 const Eigen::VectorXd& qd,
                                                 const Eigen::VectorXd& qdd) const {
  Eigen::VectorXd tau(n_);
  inverse_dynamics(q, qd, qdd, tau);
  return tau;
}

void RigidBodyModel::inverse_dynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                      const Eigen::Ref<const Eigen::VectorXd>& qd,
                                      const Eigen::Ref<const Eigen::VectorXd>& qdd,
                                      Eigen::Ref<Eigen::VectorXd> tau) const {
  check_size(q, "q");
  check_size(qd, "qd");
  check_size(qdd, "qdd");
  check_size(tau, "tau");
  Rotations rot;
  rotations(q.data(), rot);
  std::array<double, kMaxJoints> t;
  rnea(rot, qd.data(), qdd.data(), -gravity_, t.data());
  for (int i = 0; i < n_; ++i) {
    const JointData& j = joints_[i];
    const double sign = qd[i] > 0.0 ? 1.0 : (qd[i] < 0.0 ? -1.0 : 0.0);
    tau[i] = t[i] + j.armature * qdd[i] + j.fv * qd[i] + j.fc * sign;
  }
}

void RigidBodyModel::path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                                       const Eigen::VectorXd& fpp, TorqueCoefficients& out) const {
  check_size(q, "q");
  check_size(fp, "fp");
  check_size(fpp, "fpp");
  out.a.resize(n_);
  out.b.resize(n_);
  out.c.resize(n_);
  out.d.resize(n_);
  Rotations rot;
  rotations(q.data(), rot);
  // Three rigid-body passes without friction (docs/method.md §1.3): with gravity and no
  // motion gives c; without gravity, ID(f, 0, f') = M f' = a and ID(f, f', f'') =
  // M f'' + C(f, f') f' = b, which equals "ID with gravity minus c" exactly.
  rnea(rot, nullptr, nullptr, -gravity_, out.c.data());
  rnea(rot, nullptr, fp.data(), Eigen::Vector3d::Zero(), out.a.data());
  rnea(rot, fp.data(), fpp.data(), Eigen::Vector3d::Zero(), out.b.data());
  for (int i = 0; i < n_; ++i) {
    const JointData& j = joints_[i];
    out.a[i] += j.armature * fp[i];
    out.b[i] += j.armature * fpp[i];
    // With sdot > 0, sign(qd) = sign(f' sdot) = sign(f'); sign(0) = 0 as in
    // inverse_dynamics, so tau(s) from these coefficients equals inverse_dynamics exactly.
    const double sign = fp[i] > 0.0 ? 1.0 : (fp[i] < 0.0 ? -1.0 : 0.0);
    out.c[i] += j.fc * sign;
    out.d[i] = j.fv * fp[i];
  }
}

Eigen::MatrixXd RigidBodyModel::mass_matrix(const Eigen::VectorXd& q) const {
  Eigen::MatrixXd m(n_, n_);
  mass_matrix(q, m);
  return m;
}

void RigidBodyModel::mass_matrix(const Eigen::Ref<const Eigen::VectorXd>& q,
                                 Eigen::Ref<Eigen::MatrixXd> out) const {
  check_size(q, "q");
  if (out.rows() != n_ || out.cols() != n_) {
    throw std::invalid_argument("mass_matrix: out must be dof x dof");
  }
  Rotations rot;
  rotations(q.data(), rot);
  // Column k = ID(q, 0, e_k) without gravity: n cheap velocity-free passes.
  std::array<double, kMaxJoints> unit{};
  std::array<double, kMaxJoints> col;
  for (int k = 0; k < n_; ++k) {
    unit[k] = 1.0;
    rnea(rot, nullptr, unit.data(), Eigen::Vector3d::Zero(), col.data());
    unit[k] = 0.0;
    for (int i = 0; i < n_; ++i) out(i, k) = col[i];
  }
  // The passes are symmetric only to round-off; make M exactly symmetric for Cholesky users.
  for (int k = 0; k < n_; ++k) {
    for (int i = k + 1; i < n_; ++i) {
      const double v = 0.5 * (out(i, k) + out(k, i));
      out(i, k) = v;
      out(k, i) = v;
    }
    out(k, k) += joints_[k].armature;
  }
}

Eigen::VectorXd RigidBodyModel::gravity_torque(const Eigen::VectorXd& q) const {
  Eigen::VectorXd g(n_);
  gravity_torque(q, g);
  return g;
}

void RigidBodyModel::gravity_torque(const Eigen::Ref<const Eigen::VectorXd>& q,
                                    Eigen::Ref<Eigen::VectorXd> out) const {
  check_size(q, "q");
  check_size(out, "out");
  Rotations rot;
  rotations(q.data(), rot);
  rnea(rot, nullptr, nullptr, -gravity_, out.data());
}

Eigen::VectorXd RigidBodyModel::coriolis_torque(const Eigen::VectorXd& q,
                                                const Eigen::VectorXd& qd) const {
  check_size(q, "q");
  check_size(qd, "qd");
  Rotations rot;
  rotations(q.data(), rot);
  Eigen::VectorXd c(n_);
  rnea(rot, qd.data(), nullptr, Eigen::Vector3d::Zero(), c.data());
  return c;
}

Eigen::VectorXd RigidBodyModel::friction_torque(const Eigen::VectorXd& qd) const {
  check_size(qd, "qd");
  Eigen::VectorXd f(n_);
  for (int i = 0; i < n_; ++i) {
    const double sign = qd[i] > 0.0 ? 1.0 : (qd[i] < 0.0 ? -1.0 : 0.0);
    f[i] = joints_[i].fv * qd[i] + joints_[i].fc * sign;
  }
  return f;
}

std::vector<Eigen::Isometry3d> RigidBodyModel::link_poses(
    const Eigen::Ref<const Eigen::VectorXd>& q) const {
  check_size(q, "q");
  Rotations rot;
  rotations(q.data(), rot);
  std::vector<Eigen::Isometry3d> poses(n_);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int i = 0; i < n_; ++i) {
    t.translation() += t.linear() * joints_[i].p;
    t.linear() = t.linear() * rot.r[i];
    poses[i] = t;
  }
  return poses;
}

Eigen::Isometry3d RigidBodyModel::tool_pose(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  check_size(q, "q");
  Rotations rot;
  rotations(q.data(), rot);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int i = 0; i < n_; ++i) {
    t.translation() += t.linear() * joints_[i].p;
    t.linear() = t.linear() * rot.r[i];
  }
  return t * tool_;
}

Jacobian RigidBodyModel::jacobian(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  Jacobian j(6, n_);
  jacobian(q, j);
  return j;
}

void RigidBodyModel::jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Jacobian& out) const {
  check_size(q, "q");
  out.resize(6, n_);
  Rotations rot;
  rotations(q.data(), rot);
  std::array<Eigen::Vector3d, kMaxJoints> origin;  // joint origins in the base frame
  std::array<Eigen::Vector3d, kMaxJoints> axis;    // joint axes in the base frame
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int i = 0; i < n_; ++i) {
    p += r * joints_[i].p;
    r = r * rot.r[i];
    origin[i] = p;
    axis[i] = r * joints_[i].axis;
  }
  const Eigen::Vector3d tip = p + r * tool_.translation();
  for (int i = 0; i < n_; ++i) {
    out.block<3, 1>(0, i) = axis[i].cross(tip - origin[i]);
    out.block<3, 1>(3, i) = axis[i];
  }
}

const char* to_string(ArmatureModel armature) {
  switch (armature) {
    case ArmatureModel::kReflectedRotor: return "reflected_rotor";
    case ArmatureModel::kLinkInertia: return "link_inertia";
  }
  return "?";
}

}  // namespace optrack::engine
