#pragma once
// The boundary between the scene (optrack_sim) and Bullet. Bullet (four shared objects) is
// linked only into a module of its own, liboptrack_bullet.so (bullet_world.cpp), which a Scene
// loads (engine/module_loader.hpp) when the first one is built: programs that never simulate
// (`optrack optimise`, `optrack --help`, optrackd until its first identification or tracking
// session) do not load Bullet at start-up. The module gets the cell as plain data (the
// multibody's links in Bullet's own terms, worked out by scene.cpp) and is driven through the
// virtual calls of BulletWorld, so it needs no symbol of optrack's libraries.
#include <Eigen/Geometry>
#include <vector>

#include "optrack/sim/scene.hpp"

namespace optrack::sim::internal {

/// One link of the multibody, as btMultiBody::setupRevolute / setupFixed take it.
struct LinkSetup {
  bool revolute = true;  ///< else fixed to its parent
  int parent = -1;       ///< link index, -1 = the base
  double mass_kg = 0.0;
  Eigen::Vector3d inertia_kg_m2 = Eigen::Vector3d::Zero();  ///< principal moments
  Eigen::Matrix3d rot_parent_to_this = Eigen::Matrix3d::Identity();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< revolute: joint axis, this frame
  Eigen::Vector3d parent_com_to_pivot_m = Eigen::Vector3d::Zero();  ///< parent frame
  Eigen::Vector3d pivot_to_com_m = Eigen::Vector3d::Zero();         ///< this frame
};

/// A probe part: a capsule along +y of its own (massless, fixed) link.
struct ProbePartSetup {
  int link = -1;
  double radius_m = 0.0;
  double height_m = 0.0;  ///< between the centres of the caps
};

/// Per joint: friction and the position limits the constraint holds.
struct JointSetup {
  double viscous = 0.0;  ///< [N m s/rad], applied explicitly each step
  double coulomb = 0.0;  ///< [N m], 0 = no friction motor
  bool limited = false;  ///< either bound finite
  double lower = 0.0, upper = 0.0;  ///< [rad], may be infinite
};

struct WorldSetup {
  Eigen::Vector3d gravity_m_s2 = Eigen::Vector3d::Zero();
  double step_s = 0.001;
  double friction_smoothing_rad_s = 0.01;
  ContactOptions contact;
  /// The robot's joints (links 0..dof-1), then the tool link and the probe parts if any.
  std::vector<LinkSetup> links;
  int dof = 0;
  bool has_tool_link = false;  ///< link dof, collider like the robot's
  std::vector<ProbePartSetup> probe_parts;
  std::vector<JointSetup> joints;
  /// The bar: capsules of one radius (each along +y of its pose, base frame); none = no bar.
  struct BarCapsule {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    double length_m = 0.0;
  };
  std::vector<BarCapsule> bar_capsules;
  double bar_radius_m = 0.0;
  double bar_friction = 0.0;
};

/// The Bullet world of one scene.
class BulletWorld {
 public:
  virtual ~BulletWorld() = default;
  /// Joint state set, forces cleared, colliders placed (forward kinematics).
  virtual void reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) = 0;
  virtual Eigen::VectorXd q() const = 0;
  virtual Eigen::VectorXd qd() const = 0;
  /// The world pose of link `link`'s collider (its centre of mass, principal axes).
  virtual Eigen::Isometry3d link_frame(int link) const = 0;
  /// One physics step of step_s with the drives' torques `tau` [N m] (after saturation,
  /// before friction); `q`, `qd` are the joint state at the step's start.
  virtual void step(const Eigen::VectorXd& tau, const Eigen::VectorXd& q, const Eigen::VectorXd& qd) = 0;
  /// The probe's contacts with the bar after the last step (appended to `out`).
  virtual void probe_contacts(std::vector<ProbeContact>& out) const = 0;
};

/// The module's one entry point, `optrack_create_bullet_world`; the caller owns the world.
using CreateBulletWorldFn = BulletWorld* (*)(const WorldSetup& setup);
inline constexpr const char* kBulletModuleFile = "liboptrack_bullet.so";
inline constexpr const char* kBulletModuleEntry = "optrack_create_bullet_world";

}  // namespace optrack::sim::internal
