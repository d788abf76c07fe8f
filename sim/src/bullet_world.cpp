// liboptrack_bullet.so (bullet_world.hpp): the Bullet world of a Scene — the multibody, its
// colliders, friction motors and joint limits, the probe and the bar — built from the plain
// description scene.cpp works out, stepped, and read back (joint state, probe contacts).
// docs/simulation.md says why the cell is built this way.
#include <BulletCollision/CollisionShapes/btCapsuleShape.h>
#include <BulletCollision/CollisionShapes/btCompoundShape.h>
#include <BulletCollision/CollisionShapes/btSphereShape.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "bullet_world.hpp"

static_assert(sizeof(btScalar) == sizeof(double), "optrack_sim needs Bullet in double precision (bullet-float64)");

namespace optrack::sim::internal {

namespace {

// Collision groups: robot links collide with nothing (their colliders exist only so that
// Bullet solves their motors and limits, docs/simulation.md §2); the probe only with the bar.
constexpr int kRobotGroup = 1;
constexpr int kProbeGroup = 2;
constexpr int kBarGroup = 4;
// Joint-limit constraints are in the solver only near a limit (two rows per joint and
// iteration otherwise, for nothing): within this margin [rad], with hysteresis. A joint moves
// at most v_max dt = 8 mrad per step.
constexpr double kLimitMargin = 0.1;

btVector3 bt(const Eigen::Vector3d& v) { return btVector3(v.x(), v.y(), v.z()); }
Eigen::Vector3d eig(const btVector3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

btQuaternion bt_quat(const Eigen::Matrix3d& r) {
  const Eigen::Quaterniond q(r);
  return btQuaternion(q.x(), q.y(), q.z(), q.w());
}

Eigen::Isometry3d eig(const btTransform& t) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  const btMatrix3x3& b = t.getBasis();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.linear()(r, c) = b[r][c];
  }
  out.translation() = eig(t.getOrigin());
  return out;
}

btTransform bt(const Eigen::Isometry3d& t) {
  btMatrix3x3 b;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) b[r][c] = t.linear()(r, c);
  }
  return btTransform(b, bt(Eigen::Vector3d(t.translation())));
}

// The multibody world with one hook: a callback between collision detection and the
// constraint solver (used to clean up the bar's contacts, see World::filter_bar_contacts).
class SceneWorld final : public btMultiBodyDynamicsWorld {
 public:
  using btMultiBodyDynamicsWorld::btMultiBodyDynamicsWorld;
  std::function<void()> before_solve;
  void solveConstraints(btContactSolverInfo& info) override {
    if (before_solve) before_solve();
    btMultiBodyDynamicsWorld::solveConstraints(info);
  }
};

class World final : public BulletWorld {
 public:
  explicit World(const WorldSetup& setup);
  ~World() override {
    for (auto& c : constraints) world.removeMultiBodyConstraint(c.get());
    for (std::size_t i = 0; i < limits.size(); ++i) {
      if (limit_active[i]) world.removeMultiBodyConstraint(limits[i].get());
    }
    for (auto& c : colliders) world.removeCollisionObject(c.get());
    if (bar_object) world.removeCollisionObject(bar_object.get());
    if (mb) world.removeMultiBody(mb.get());
  }

  void reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) override;
  Eigen::VectorXd q() const override {
    Eigen::VectorXd out(dof);
    for (int i = 0; i < dof; ++i) out[i] = mb->getJointPos(i);
    return out;
  }
  Eigen::VectorXd qd() const override {
    Eigen::VectorXd out(dof);
    for (int i = 0; i < dof; ++i) out[i] = mb->getJointVel(i);
    return out;
  }
  Eigen::Isometry3d link_frame(int link) const override {
    return eig(colliders[static_cast<std::size_t>(link)]->getWorldTransform());
  }
  void step(const Eigen::VectorXd& tau, const Eigen::VectorXd& qn, const Eigen::VectorXd& qdn) override;
  void probe_contacts(std::vector<ProbeContact>& out) const override;

 private:
  int probe_part(const btCollisionObject* o) const {
    for (std::size_t k = 0; k < probe_colliders.size(); ++k) {
      if (probe_colliders[k] == o) return static_cast<int>(k);
    }
    return -1;
  }
  void filter_bar_contacts();

  const int dof;
  const double dt;
  const double friction_smoothing;
  const std::vector<JointSetup> joints;

  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btMultiBodyConstraintSolver solver;
  SceneWorld world{&dispatcher, &broadphase, &solver, &config};

  std::vector<std::unique_ptr<btCollisionShape>> shapes;  // owned, children included
  std::unique_ptr<btMultiBody> mb;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyConstraint>> constraints;
  // Joint limits (null for unlimited joints) and whether each is in the world now.
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;
  std::vector<bool> limit_active;
  std::vector<btMultiBodyJointMotor*> frictions;  // per joint, null if Fc = 0
  // Probe parts: one zero-mass fixed link per capsule, framed on the capsule so that its
  // collider is the plain capsule. A single capsule against the bar's compound is Bullet's
  // compound-vs-convex path, which visits only the bar capsules near that part; a compound
  // probe took the compound-compound path over the union of both parts' bounding boxes,
  // 20-30 % of the step.
  std::vector<btMultiBodyLinkCollider*> probe_colliders;
  std::unique_ptr<btCollisionObject> bar_object;

  // One contact per probe part and contact region. Capsules of a chain overlap at every
  // joint (each cap reaches a bar radius past its segment end, and on the inside of a bend
  // neighbouring cylinders overlap too), so near a joint the probe touches two or three
  // capsules whose soft contacts add up: the contact there is several times stiffer than
  // elsewhere and, from a cap, pushes along the bar. With k = 3e5 N/m that was a 10 %
  // force ripple at the segment period. Keeping only the deepest point of each cluster
  // (points of one probe part within kClusterRadius on the bar) leaves the contact with the
  // union's surface: the penetration into a union of overlapping solids is the largest
  // penetration into any of them. The same holds for the older points a persistent
  // manifold keeps: capsule-capsule contact is a point, one point per part suffices (and
  // each extra point costs solver rows).
  static constexpr double kClusterRadius = 0.002;
  struct BarPoint {
    btPersistentManifold* manifold;
    int index;
    int part;
    Eigen::Vector3d position;
    double distance;
    bool keep;
  };
  std::vector<BarPoint> bar_points;
};

World::World(const WorldSetup& setup)
    : dof(setup.dof), dt(setup.step_s), friction_smoothing(setup.friction_smoothing_rad_s), joints(setup.joints) {
  const ContactOptions& co = setup.contact;
  world.setGravity(bt(setup.gravity_m_s2));
  world.before_solve = [this] { filter_bar_contacts(); };
  btContactSolverInfo& info = world.getSolverInfo();
  info.m_numIterations = co.solver_iterations;
  info.m_solverMode |= SOLVER_USE_2_FRICTION_DIRECTIONS;

  // --- the multibody (docs/simulation.md §2) ----------------------------------------------
  mb = std::make_unique<btMultiBody>(static_cast<int>(setup.links.size()), 1.0, btVector3(1.0, 1.0, 1.0),
                                     /*fixedBase=*/true, /*canSleep=*/false);
  mb->setBaseWorldTransform(btTransform::getIdentity());
  for (std::size_t k = 0; k < setup.links.size(); ++k) {
    const LinkSetup& l = setup.links[k];
    const int i = static_cast<int>(k);
    if (l.revolute) {
      mb->setupRevolute(i, l.mass_kg, bt(l.inertia_kg_m2), l.parent, bt_quat(l.rot_parent_to_this), bt(l.axis),
                        bt(l.parent_com_to_pivot_m), bt(l.pivot_to_com_m), /*disableParentCollision=*/true);
    } else {
      mb->setupFixed(i, l.mass_kg, bt(l.inertia_kg_m2), l.parent, bt_quat(l.rot_parent_to_this),
                     bt(l.parent_com_to_pivot_m), bt(l.pivot_to_com_m));
    }
  }
  mb->finalizeMultiDof();
  mb->setLinearDamping(0.0);
  mb->setAngularDamping(0.0);
  mb->setHasSelfCollision(false);
  mb->setUseGyroTerm(true);
  world.addMultiBody(mb.get());

  // --- colliders ---------------------------------------------------------------------------
  auto sphere = std::make_unique<btSphereShape>(0.01);
  btCollisionShape* link_shape = sphere.get();
  shapes.push_back(std::move(sphere));
  const int robot_links = dof + (setup.has_tool_link ? 1 : 0);
  for (int i = 0; i < robot_links; ++i) {
    auto c = std::make_unique<btMultiBodyLinkCollider>(mb.get(), i);
    c->setCollisionShape(link_shape);
    world.addCollisionObject(c.get(), kRobotGroup, 0);
    mb->getLink(i).m_collider = c.get();
    colliders.push_back(std::move(c));
  }
  for (const ProbePartSetup& part : setup.probe_parts) {
    auto cap = std::make_unique<btCapsuleShape>(part.radius_m, part.height_m);
    auto pc = std::make_unique<btMultiBodyLinkCollider>(mb.get(), part.link);
    pc->setCollisionShape(cap.get());
    pc->setFriction(co.probe_friction);
    pc->setRestitution(0.0);
    pc->setContactStiffnessAndDamping(co.stiffness_N_per_m, co.damping_N_s_per_m);
    world.addCollisionObject(pc.get(), kProbeGroup, kBarGroup);
    mb->getLink(part.link).m_collider = pc.get();
    probe_colliders.push_back(pc.get());
    colliders.push_back(std::move(pc));
    shapes.push_back(std::move(cap));
  }

  // --- friction, limits --------------------------------------------------------------------
  // The drives apply their torque with addJointTorque (Bullet clears it after every step).
  // In 3.24 that corrupts Bullet's joint feedback (docs/simulation.md §5); the sensor does not
  // use joint feedback, and this saves a solver row per joint over velocity motors.
  for (int i = 0; i < dof; ++i) {
    const JointSetup& j = joints[static_cast<std::size_t>(i)];
    frictions.push_back(nullptr);
    if (j.coulomb > 0.0) {
      // Coulomb friction: a motor driving the joint to rest, its impulse bound set each step
      // (see scene.hpp and step()).
      auto fr = std::make_unique<btMultiBodyJointMotor>(mb.get(), i, 0.0, 0.0);
      frictions.back() = fr.get();
      world.addMultiBodyConstraint(fr.get());
      constraints.push_back(std::move(fr));
    }
    limits.emplace_back();
    limit_active.push_back(false);
    if (j.limited) {
      const double lo = std::isfinite(j.lower) ? j.lower : -1e9;
      const double hi = std::isfinite(j.upper) ? j.upper : 1e9;
      limits.back() = std::make_unique<btMultiBodyJointLimitConstraint>(mb.get(), i, lo, hi);
    }
  }

  // --- the bar ----------------------------------------------------------------------------
  if (!setup.bar_capsules.empty()) {
    auto compound = std::make_unique<btCompoundShape>(true, static_cast<int>(setup.bar_capsules.size() + 1));
    for (const auto& c : setup.bar_capsules) {
      auto cap = std::make_unique<btCapsuleShape>(setup.bar_radius_m, c.length_m);
      compound->addChildShape(bt(c.pose), cap.get());
      shapes.push_back(std::move(cap));
    }
    bar_object = std::make_unique<btCollisionObject>();
    bar_object->setCollisionShape(compound.get());
    bar_object->setWorldTransform(btTransform::getIdentity());
    bar_object->setCollisionFlags(bar_object->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
    bar_object->setFriction(setup.bar_friction);
    bar_object->setRestitution(0.0);
    bar_object->setContactStiffnessAndDamping(co.stiffness_N_per_m, co.damping_N_s_per_m);
    world.addCollisionObject(bar_object.get(), kBarGroup, kProbeGroup);
    shapes.push_back(std::move(compound));
  }
}

void World::filter_bar_contacts() {
  if (!bar_object || probe_colliders.empty()) return;
  bar_points.clear();
  const int manifolds = dispatcher.getNumManifolds();
  for (int k = 0; k < manifolds; ++k) {
    btPersistentManifold* pm = dispatcher.getManifoldByIndexInternal(k);
    const bool bar0 = pm->getBody0() == bar_object.get();
    if (!bar0 && pm->getBody1() != bar_object.get()) continue;
    for (int p = 0; p < pm->getNumContacts(); ++p) {
      const btManifoldPoint& pt = pm->getContactPoint(p);
      const int part = probe_part(bar0 ? pm->getBody1() : pm->getBody0());
      const Eigen::Vector3d x = bar0 ? eig(pt.getPositionWorldOnA()) : eig(pt.getPositionWorldOnB());
      bar_points.push_back({pm, p, part, x, pt.getDistance(), true});
    }
  }
  for (std::size_t i = 0; i < bar_points.size(); ++i) {
    for (std::size_t j = i + 1; j < bar_points.size(); ++j) {
      BarPoint& a = bar_points[i];
      BarPoint& b = bar_points[j];
      if (!a.keep || !b.keep || a.part != b.part) continue;
      if ((a.position - b.position).squaredNorm() > kClusterRadius * kClusterRadius) continue;
      // Deepest wins; ties (identical geometry) keep the first, deterministically.
      (b.distance < a.distance ? a : b).keep = false;
    }
  }
  // Remove from the back of each manifold so indices stay valid.
  for (auto it = bar_points.rbegin(); it != bar_points.rend(); ++it) {
    if (!it->keep) it->manifold->removeContactPoint(it->index);
  }
}

void World::reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd) {
  for (int i = 0; i < dof; ++i) {
    mb->setJointPos(i, q[i]);
    mb->setJointVel(i, qd[i]);
  }
  mb->clearForcesAndTorques();
  mb->clearConstraintForces();
  // Collider poses are only valid after forward kinematics (docs/simulation.md §2).
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  world_to_local.resize(mb->getNumLinks() + 1);
  local_origin.resize(mb->getNumLinks() + 1);
  mb->forwardKinematics(world_to_local, local_origin);
  mb->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
}

void World::step(const Eigen::VectorXd& tau, const Eigen::VectorXd& qn, const Eigen::VectorXd& qdn) {
  for (int i = 0; i < dof; ++i) {
    const JointSetup& j = joints[static_cast<std::size_t>(i)];
    mb->addJointTorque(i, tau[i] - j.viscous * qdn[i]);  // viscous friction, explicit
    if (limits[i]) {
      const double room = std::min(qn[i] - j.lower, j.upper - qn[i]);
      if (!limit_active[i] && room < kLimitMargin) {
        world.addMultiBodyConstraint(limits[i].get());
        limit_active[i] = true;
      } else if (limit_active[i] && room > 2.0 * kLimitMargin) {
        world.removeMultiBodyConstraint(limits[i].get());
        limit_active[i] = false;
      }
    }
    if (frictions[i] != nullptr) {
      // |tau_f| <= Fc tanh(|qd| / v_s): the smooth Coulomb law of irb140.json, with the bound
      // taken at the step's start velocity (explicit) and the direction implicit.
      frictions[i]->setVelocityTarget(0.0, 1.0);
      frictions[i]->setMaxAppliedImpulse(j.coulomb * std::tanh(std::abs(qdn[i]) / friction_smoothing) * dt);
    }
  }
  // Exactly one internal step of dt per call (maxSubSteps = 0: no interpolation).
  world.stepSimulation(dt, 0, dt);
}

void World::probe_contacts(std::vector<ProbeContact>& out) const {
  if (probe_colliders.empty()) return;
  const int manifolds = dispatcher.getNumManifolds();
  for (int k = 0; k < manifolds; ++k) {
    const btPersistentManifold* pm = dispatcher.getManifoldByIndexInternal(k);
    const int part0 = probe_part(pm->getBody0());
    const int part1 = part0 >= 0 ? -1 : probe_part(pm->getBody1());
    if (part0 < 0 && part1 < 0) continue;
    const double sign = part0 >= 0 ? 1.0 : -1.0;
    for (int p = 0; p < pm->getNumContacts(); ++p) {
      const btManifoldPoint& pt = pm->getContactPoint(p);
      // m_normalWorldOnB points from B to A; the solver's impulses push A along it
      // (docs/simulation.md §6).
      const Eigen::Vector3d nrm = eig(pt.m_normalWorldOnB);
      const Eigen::Vector3d f = sign *
          (nrm * pt.m_appliedImpulse + eig(pt.m_lateralFrictionDir1) * pt.m_appliedImpulseLateral1 +
           eig(pt.m_lateralFrictionDir2) * pt.m_appliedImpulseLateral2) / dt;
      ProbeContact c;
      c.part = part0 >= 0 ? part0 : part1;
      c.point_m = sign > 0.0 ? eig(pt.getPositionWorldOnA()) : eig(pt.getPositionWorldOnB());
      c.normal = sign * nrm;
      c.force_N = f;
      c.normal_force_N = pt.m_appliedImpulse / dt;
      c.penetration_m = -pt.getDistance();
      if (c.normal_force_N > 0.0 || f.squaredNorm() > 0.0) out.push_back(c);
    }
  }
}

}  // namespace

}  // namespace optrack::sim::internal

extern "C" __attribute__((visibility("default"))) optrack::sim::internal::BulletWorld* optrack_create_bullet_world(
    const optrack::sim::internal::WorldSetup& setup) {
  return new optrack::sim::internal::World(setup);
}
