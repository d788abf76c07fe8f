#pragma once
// Serial revolute robots: the plain-data description (docs/robot-format.md) and the
// rigid-body torque model built from it (docs/method.md §1.3).
//
// Frame conventions (URDF): frame 0 is the base (world) frame. Joint i's frame sits at
// `origin` in the frame of link i-1 (link 0 = base); link i's frame is joint i's frame rotated
// by q_i about `axis`. Link inertials are given in their link frame. The tool (TCP) frame is
// fixed to the last link.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "optrack/engine/torque_model.hpp"

namespace optrack::engine {

/// A fixed rigid transform: translation, then rotation given as URDF roll-pitch-yaw,
/// R = Rz(yaw) * Ry(pitch) * Rx(roll) (rotations about the fixed parent axes x, y, z).
struct Origin {
  Eigen::Vector3d xyz_m = Eigen::Vector3d::Zero();    ///< translation in the parent frame [m]
  Eigen::Vector3d rpy_rad = Eigen::Vector3d::Zero();  ///< roll, pitch, yaw [rad]
};

/// R = Rz(yaw) Ry(pitch) Rx(roll) (URDF convention).
Eigen::Matrix3d rpy_to_rotation(const Eigen::Vector3d& rpy_rad);
/// The transform parent <- child that `origin` describes.
Eigen::Isometry3d to_isometry(const Origin& origin);

/// Mass properties of one rigid body (URDF <inertial> convention).
struct Inertial {
  double mass_kg = 0.0;                             ///< [kg], >= 0
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();  ///< centre of mass in the body frame [m]
  /// Inertia tensor about the centre of mass, axes parallel to the body frame [kg m^2].
  /// Symmetric, positive semi-definite, principal moments obeying the triangle inequality.
  Eigen::Matrix3d inertia_kg_m2 = Eigen::Matrix3d::Zero();
};

/// Why `inertia_kg_m2` is not a physically realisable inertia tensor about a centre of mass
/// (not symmetric, not positive semi-definite, principal moments violating I1 + I2 >= I3,
/// non-finite), or an empty string if it is one.
std::string inertia_tensor_problem(const Eigen::Matrix3d& inertia_kg_m2);

/// Per-joint limits. An infinite value means "no limit".
struct JointLimits {
  double lower = -std::numeric_limits<double>::infinity();       ///< position [rad]
  double upper = std::numeric_limits<double>::infinity();        ///< position [rad], >= lower
  double velocity = std::numeric_limits<double>::infinity();     ///< |qd| bound [rad/s], > 0
  double torque_min = -std::numeric_limits<double>::infinity();  ///< [N m]
  double torque_max = std::numeric_limits<double>::infinity();   ///< [N m], >= torque_min
  std::optional<double> acceleration;                            ///< |qdd| bound [rad/s^2], > 0
};

/// Joint friction tau_f = viscous * qd + coulomb * sign(qd), sign(0) = 0.
struct JointFriction {
  double viscous = 0.0;  ///< Fv [N m s/rad], >= 0
  double coulomb = 0.0;  ///< Fc [N m], >= 0
};

struct JointDescription {
  std::string name;  ///< unique, non-empty
  /// Joint frame in the parent link's frame (at q = 0 the link frame coincides with it).
  Origin origin;
  /// Rotation axis in the joint frame, unit length; q > 0 turns right-handed about it.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  JointLimits limits;
  JointFriction friction;
  /// Reflected motor (rotor) inertia J_m about the joint axis [kg m^2], >= 0. How it enters
  /// the dynamics is a model option (RigidBodyModelOptions::armature); by default it adds
  /// J_m qdd to this joint's torque only (no gyroscopic coupling of the rotor is modelled).
  double armature_kg_m2 = 0.0;
  /// The link this joint moves, in that link's frame.
  Inertial link;
};

/// A serial chain of revolute joints (plain data, SI units). The base link's own mass
/// properties do not enter the joint torques of a fixed-base robot and are not stored.
struct RobotDescription {
  /// Most joints a description may have (the dynamics run on fixed-size stack storage, so
  /// they are allocation-free and thread-safe; no industrial arm comes near this).
  static constexpr int kMaxJoints = 32;

  std::string name;                                                 ///< non-empty
  Eigen::Vector3d gravity_m_s2 = Eigen::Vector3d(0.0, 0.0, -9.81);  ///< in the base frame [m/s^2]
  std::vector<JointDescription> joints;                             ///< base to tip, 1..kMaxJoints
  Origin tool;  ///< tool (TCP) frame relative to the last link's frame

  int dof() const { return static_cast<int>(joints.size()); }
  /// Throws std::invalid_argument naming the first offending field, e.g.
  /// "joints[2] (joint_3).limits: lower > upper".
  void validate() const;
};

/// A rigid load fixed to the last link (gripper + workpiece, probe, sensor tool side).
/// Its centre of mass and inertia axes are given in the **tool frame**
/// (RobotDescription::tool), like ABB's loaddata in the tool0 frame.
struct Payload {
  double mass_kg = 0.0;                                     ///< [kg], >= 0
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();          ///< in the tool frame [m]
  Eigen::Matrix3d inertia_kg_m2 = Eigen::Matrix3d::Zero();  ///< about the com, tool axes [kg m^2]
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

/// How a joint's armature J_m (JointDescription::armature_kg_m2) enters the dynamics.
enum class ArmatureModel {
  /// The physical reflected-rotor model: the rotor spins at the gear ratio times qd_i, so
  /// after reflection through the gearbox it adds J_m qdd_i to joint i's own torque only,
  /// i.e. J_m on the diagonal of M(q) and nothing in C(q, qd) or g(q) (the rotor's
  /// gyroscopic terms are neglected, as is usual for high gear ratios).
  kReflectedRotor,
  /// J_m added to link i's inertia tensor about joint i's axis a_i (I_link += J_m a_i a_i^T,
  /// no mass). This is what the Bullet simulation does (sim/scene.hpp, "Armature":
  /// btMultiBody has no rotor inertia): the extra inertia then also reacts to the motion of
  /// the joints *before* i, so M(q) gains off-diagonal terms of the size of J_m wherever an
  /// earlier joint's axis has a component along a_i (IRB140: +J_m3 on M22 and M23), plus the
  /// matching Coriolis terms. Identical to kReflectedRotor for joints whose links no earlier
  /// joint turns about a_i (IRB140 joints 1 and 2). Gravity torques are the same in both.
  kLinkInertia,
};
/// "reflected_rotor" | "link_inertia" (the problem JSON's "armature" names).
const char* to_string(ArmatureModel armature);

/// Modelling choices of RigidBodyModel that are not properties of the robot itself.
struct RigidBodyModelOptions {
  ArmatureModel armature = ArmatureModel::kReflectedRotor;
};

/// Geometric Jacobian: rows 0-2 linear velocity of the tool point, rows 3-5 angular velocity,
/// both in the base frame; one column per joint.
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic>;

/// Rigid-body model tau = M(q) qdd + C(q, qd) qd + g(q) + Fv qd + Fc sign(qd) + J_m qdd, by
/// recursive Newton-Euler (Luh-Walker-Paul) in link frames. The J_m qdd term is that of
/// ArmatureModel::kReflectedRotor (the default); with kLinkInertia J_m is part of the link
/// inertias inside M(q) and C(q, qd) instead (see ArmatureModel).
///
/// All methods are const and use only stack storage: one model may be shared by any number
/// of threads, and the out-parameter overloads never allocate once their outputs are sized.
/// Vectors must have dof() entries (std::invalid_argument otherwise).
class RigidBodyModel final : public TorqueModel {
 public:
  /// Validates both arguments (std::invalid_argument naming the field). The payload is merged
  /// into the last link's inertial.
  explicit RigidBodyModel(RobotDescription robot, Payload payload = {},
                          RigidBodyModelOptions options = {});

  int dof() const override { return n_; }

  /// Full inverse dynamics [N m], friction included: Coulomb as Fc sign(qd) with sign(0) = 0
  /// (no smoothing), so the path coefficients below are exact for sdot > 0.
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                                   const Eigen::VectorXd& qdd) const override;
  void inverse_dynamics_into(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                             const Eigen::VectorXd& qdd, Eigen::VectorXd& tau) const override {
    tau.resize(n_);
    inverse_dynamics(q, qd, qdd, tau);
  }
  void inverse_dynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                        const Eigen::Ref<const Eigen::VectorXd>& qd,
                        const Eigen::Ref<const Eigen::VectorXd>& qdd,
                        Eigen::Ref<Eigen::VectorXd> tau) const;

  /// tau_i = a_i sddot + b_i sdot^2 + c_i + d_i sdot along q = f(s), for sdot > 0
  /// (docs/method.md §1.3, the inverse-dynamics trick with friction added by hand):
  ///   a = M(f) f' (armature included),  b = M(f) f'' + C(f, f') f',
  ///   c = g(f) + Fc sign(f'),           d = Fv f'.
  /// Implemented as c = ID(f, 0, 0), a = ID(f, 0, f') - g, b = ID(f, f', f'') - g on the
  /// rigid body only, sharing one forward-kinematics pass. Allocation-free when `out` is sized.
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& fpp, TorqueCoefficients& out) const override;
  std::unique_ptr<TorqueModel> clone() const override;
  bool jumps_at_reversal(int joint) const override;

  /// Joint-space inertia M(q) [kg m^2] (symmetric positive definite), armature included.
  Eigen::MatrixXd mass_matrix(const Eigen::VectorXd& q) const;
  void mass_matrix(const Eigen::Ref<const Eigen::VectorXd>& q,
                   Eigen::Ref<Eigen::MatrixXd> out) const;
  /// g(q): the torque the motors must apply to hold the robot still [N m].
  Eigen::VectorXd gravity_torque(const Eigen::VectorXd& q) const;
  void gravity_torque(const Eigen::Ref<const Eigen::VectorXd>& q,
                      Eigen::Ref<Eigen::VectorXd> out) const;
  /// C(q, qd) qd: Coriolis and centrifugal torques [N m].
  Eigen::VectorXd coriolis_torque(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) const;
  /// Fv qd + Fc sign(qd) [N m].
  Eigen::VectorXd friction_torque(const Eigen::VectorXd& qd) const;

  /// Pose of the tool frame in the base frame.
  Eigen::Isometry3d tool_pose(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  /// Poses of link frames 1..n in the base frame (element i is link i+1).
  std::vector<Eigen::Isometry3d> link_poses(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  /// Geometric Jacobian of the tool frame (see Jacobian).
  Jacobian jacobian(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Jacobian& out) const;

  const RobotDescription& description() const { return robot_; }
  const Payload& payload() const { return payload_; }
  const RigidBodyModelOptions& options() const { return options_; }

 private:
  // Per-joint data after merging the payload, in the form the recursions use.
  struct JointData {
    Eigen::Vector3d p;        // joint origin in the parent link frame [m]
    Eigen::Matrix3d r0;       // parent <- joint frame rotation at q = 0
    Eigen::Matrix3d r0_k;     // r0 * [axis]x   (Rodrigues: R(q) = r0 (I + sin K + (1-cos) K^2))
    Eigen::Matrix3d r0_k2;    // r0 * [axis]x^2
    Eigen::Vector3d axis;     // unit axis in the link frame
    double mass;              // link mass (payload merged into the last link) [kg]
    Eigen::Vector3d com;      // in the link frame [m]
    Eigen::Matrix3d inertia;  // about the com [kg m^2] (+ J_m a a^T with kLinkInertia)
    double armature;          // reflected-rotor J_m on the diagonal [kg m^2] (0 with kLinkInertia)
    double fv, fc;            // friction [N m s/rad], [N m]
  };

  struct Rotations;  // per-call link rotations (robot.cpp), stack storage

  void check_size(const Eigen::Ref<const Eigen::VectorXd>& v, const char* what) const;
  void rotations(const double* q, Rotations& out) const;
  // One Newton-Euler pass: qd / qdd null means zero; base_acc = -gravity or zero.
  void rnea(const Rotations& r, const double* qd, const double* qdd,
            const Eigen::Vector3d& base_acc, double* tau) const;

  RobotDescription robot_;
  Payload payload_;
  RigidBodyModelOptions options_;
  int n_ = 0;
  std::vector<JointData> joints_;
  Eigen::Isometry3d tool_ = Eigen::Isometry3d::Identity();  // last link <- tool
  Eigen::Vector3d gravity_ = Eigen::Vector3d::Zero();
};

}  // namespace optrack::engine
