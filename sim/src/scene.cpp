#include "optrack/sim/scene.hpp"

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

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <functional>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

static_assert(sizeof(btScalar) == sizeof(double), "optrack_sim needs Bullet in double precision (bullet-float64)");

namespace optrack::sim {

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

// A body frame on the principal axes: inertia = P diag(d) P^T, P a proper rotation.
struct Principal {
  Eigen::Matrix3d p = Eigen::Matrix3d::Identity();
  Eigen::Vector3d d = Eigen::Vector3d::Zero();
};

Principal principal_axes(const Eigen::Matrix3d& inertia) {
  Principal out;
  if (inertia.cwiseAbs().maxCoeff() == 0.0) return out;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig_solver(0.5 * (inertia + inertia.transpose()));
  out.p = eig_solver.eigenvectors();
  out.d = eig_solver.eigenvalues().cwiseMax(0.0);
  if (out.p.determinant() < 0.0) out.p.col(2) = -out.p.col(2);
  return out;
}

// Rotation taking +y (Bullet's capsule axis) onto unit `dir`.
Eigen::Matrix3d rotation_y_to(const Eigen::Vector3d& dir) {
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitY(), dir).toRotationMatrix();
}


// The multibody world with one hook: a callback between collision detection and the
// constraint solver (used to clean up the bar's contacts, see Scene::Impl::filter_bar_contacts).
class SceneWorld final : public btMultiBodyDynamicsWorld {
 public:
  using btMultiBodyDynamicsWorld::btMultiBodyDynamicsWorld;
  std::function<void()> before_solve;
  void solveConstraints(btContactSolverInfo& info) override {
    if (before_solve) before_solve();
    btMultiBodyDynamicsWorld::solveConstraints(info);
  }
};

}  // namespace

ToolOptions probe_tool_options(const ProbeTool& probe, const Jr3Options& jr3) {
  ToolOptions t;
  t.mass = probe.total;
  t.colliders = {probe.stick, probe.foot};
  SensorMount s;
  s.frame = probe.sensor_frame;
  s.tool_side = probe.tool_side;
  s.jr3 = jr3;
  t.sensor = s;
  return t;
}

struct Scene::Impl {
  Impl(engine::RigidBodyModel m, const ServoOptions& servo_options,
       const VelocityServoOptions& velocity_options, double step_s)
      : model(std::move(m)),
        servo(model, servo_options, step_s),
        velocity_servo(velocity_options.model_payload
                           ? engine::RigidBodyModel(model.description(), *velocity_options.model_payload)
                           : model,
                       velocity_options, step_s) {}
  ~Impl() {
    for (auto& c : constraints) world.removeMultiBodyConstraint(c.get());
    for (std::size_t i = 0; i < limits.size(); ++i) {
      if (limit_active[i]) world.removeMultiBodyConstraint(limits[i].get());
    }
    for (auto& c : colliders) world.removeCollisionObject(c.get());
    if (bar_object) world.removeCollisionObject(bar_object.get());
    if (mb) world.removeMultiBody(mb.get());
  }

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
  int probe_part(const btCollisionObject* o) const {
    for (std::size_t k = 0; k < probe_colliders.size(); ++k) {
      if (probe_colliders[k] == o) return static_cast<int>(k);
    }
    return -1;
  }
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
  void filter_bar_contacts() {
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

  engine::RigidBodyModel model;
  JointServo servo;
  VelocityServo velocity_servo;
  std::optional<BarGeometry> bar;
  std::optional<Jr3Sensor> jr3;
  std::vector<Principal> frames;       // per Bullet link: principal axes in the link frame
  std::vector<Eigen::Vector3d> coms;   // per Bullet link: com in the link frame
  bool has_tool_link = false;
  // Tool-side body kinematics for the sensor's inertial term (finite differences).
  bool have_prev_velocity = false;
  Eigen::Vector3d prev_v = Eigen::Vector3d::Zero(), prev_w = Eigen::Vector3d::Zero();
  engine::Jacobian jac;
  Eigen::VectorXd fv, fc;  // joint friction of the plant
};

Scene::Scene(SceneOptions options) : options_(std::move(options)) {
  options_.robot.validate();
  const int n = options_.robot.dof();
  if (options_.initial_q.size() == 0) options_.initial_q = Eigen::VectorXd::Zero(n);
  if (options_.initial_q.size() != n || !options_.initial_q.allFinite()) {
    throw std::invalid_argument("SceneOptions.initial_q: must have dof finite entries");
  }
  if (!(options_.step_s > 0.0)) throw std::invalid_argument("SceneOptions.step_s: must be > 0");
  if (!(options_.friction_smoothing_rad_s > 0.0)) {
    throw std::invalid_argument("SceneOptions.friction_smoothing_rad_s: must be > 0");
  }
  if (options_.control_period_steps < 1) {
    throw std::invalid_argument("SceneOptions.control_period_steps: must be >= 1");
  }
  const ContactOptions& co = options_.contact;
  if (!(co.stiffness_N_per_m > 0.0) || !(co.damping_N_s_per_m >= 0.0) || !(co.probe_friction >= 0.0) ||
      co.solver_iterations < 1) {
    throw std::invalid_argument("SceneOptions.contact: stiffness > 0, damping >= 0, friction >= 0, iterations >= 1");
  }
  engine::Payload tool_mass;
  if (options_.tool) {
    options_.tool->mass.validate();
    tool_mass = options_.tool->mass;
    if (!options_.tool->colliders.empty() && !(tool_mass.mass_kg > 0.0)) {
      throw std::invalid_argument("SceneOptions.tool.mass: a tool with colliders needs a mass > 0");
    }
    for (std::size_t k = 0; k < options_.tool->colliders.size(); ++k) {
      const CapsuleSpec& c = options_.tool->colliders[k];
      if (!(c.radius_m > 0.0) || !c.a_m.allFinite() || !c.b_m.allFinite()) {
        throw std::invalid_argument("SceneOptions.tool.colliders[" + std::to_string(k) + "]: radius > 0, finite ends");
      }
    }
    if (options_.tool->sensor) options_.tool->sensor->tool_side.validate();
  }
  impl_ = std::make_unique<Impl>(engine::RigidBodyModel(options_.robot, tool_mass), options_.servo,
                                 options_.velocity_servo, options_.step_s);
  Impl& m = *impl_;
  const auto& joints = options_.robot.joints;
  m.fv.resize(n);
  m.fc.resize(n);
  for (int i = 0; i < n; ++i) {
    m.fv[i] = options_.joint_friction ? joints[i].friction.viscous : 0.0;
    m.fc[i] = options_.joint_friction ? joints[i].friction.coulomb : 0.0;
  }
  m.has_tool_link = options_.tool && (tool_mass.mass_kg > 0.0 || !options_.tool->colliders.empty());
  const int parts = options_.tool ? static_cast<int>(options_.tool->colliders.size()) : 0;
  const int links = n + (m.has_tool_link ? 1 + parts : 0);

  m.world.setGravity(bt(options_.robot.gravity_m_s2));
  m.world.before_solve = [&m] { m.filter_bar_contacts(); };
  btContactSolverInfo& info = m.world.getSolverInfo();
  info.m_numIterations = co.solver_iterations;
  info.m_solverMode |= SOLVER_USE_2_FRICTION_DIRECTIONS;

  // --- the multibody (docs/simulation.md §2) ----------------------------------------------
  m.mb = std::make_unique<btMultiBody>(links, 1.0, btVector3(1.0, 1.0, 1.0), /*fixedBase=*/true,
                                       /*canSleep=*/false);
  m.mb->setBaseWorldTransform(btTransform::getIdentity());
  Principal parent;  // the base: frame = robot base frame
  Eigen::Vector3d parent_com = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const engine::JointDescription& j = joints[i];
    const Eigen::Vector3d axis = j.axis.normalized();
    // Armature as rotor inertia about the joint axis, on the link (see scene.hpp).
    const Eigen::Matrix3d inertia = j.link.inertia_kg_m2 + j.armature_kg_m2 * axis * axis.transpose();
    const Principal pr = principal_axes(inertia);
    const Eigen::Matrix3d r0 = engine::rpy_to_rotation(j.origin.rpy_rad);
    // parent link frame <- this Bullet frame at q = 0 is Pp^T R0 Pi; Bullet wants its inverse.
    const Eigen::Matrix3d this_from_parent = (parent.p.transpose() * r0 * pr.p).transpose();
    m.mb->setupRevolute(i, j.link.mass_kg, bt(pr.d), i - 1, bt_quat(this_from_parent),
                        bt(pr.p.transpose() * axis), bt(parent.p.transpose() * (j.origin.xyz_m - parent_com)),
                        bt(pr.p.transpose() * j.link.com_m), /*disableParentCollision=*/true);
    m.frames.push_back(pr);
    m.coms.push_back(j.link.com_m);
    parent = pr;
    parent_com = j.link.com_m;
  }
  if (m.has_tool_link) {
    const Eigen::Isometry3d tool = engine::to_isometry(options_.robot.tool);  // last link <- tool
    const Principal pt = principal_axes(tool_mass.inertia_kg_m2);
    const Eigen::Matrix3d this_from_parent = (parent.p.transpose() * tool.linear() * pt.p).transpose();
    const Eigen::Vector3d com_in_link = tool * tool_mass.com_m;
    m.mb->setupFixed(n, tool_mass.mass_kg, bt(pt.d), n - 1, bt_quat(this_from_parent),
                     bt(parent.p.transpose() * (com_in_link - parent_com)), btVector3(0, 0, 0));
    // Frame of the tool link expressed in the last robot link's frame (for bullet_link_frames
    // and for placing colliders): rotation R_tool * P_t, origin at the tool com.
    Principal in_link;
    in_link.p = tool.linear() * pt.p;
    in_link.d = pt.d;
    m.frames.push_back(in_link);
    m.coms.push_back(com_in_link);
    // The probe parts, massless, on the tool link (see probe_colliders).
    for (int k = 0; k < parts; ++k) {
      const CapsuleSpec& cs = options_.tool->colliders[k];
      const Eigen::Vector3d axis = cs.b_m - cs.a_m;
      const Eigen::Matrix3d r = axis.norm() > 0.0 ? rotation_y_to(axis.normalized()) : Eigen::Matrix3d::Identity();
      const Eigen::Vector3d mid = 0.5 * (cs.a_m + cs.b_m);
      m.mb->setupFixed(n + 1 + k, 0.0, btVector3(0, 0, 0), n, bt_quat((pt.p.transpose() * r).transpose()),
                       bt(pt.p.transpose() * (mid - tool_mass.com_m)), btVector3(0, 0, 0));
    }
  }
  m.mb->finalizeMultiDof();
  m.mb->setLinearDamping(0.0);
  m.mb->setAngularDamping(0.0);
  m.mb->setHasSelfCollision(false);
  m.mb->setUseGyroTerm(true);
  m.world.addMultiBody(m.mb.get());

  // --- colliders ---------------------------------------------------------------------------
  auto sphere = std::make_unique<btSphereShape>(0.01);
  btCollisionShape* link_shape = sphere.get();
  m.shapes.push_back(std::move(sphere));
  for (int i = 0; i < n; ++i) {
    auto c = std::make_unique<btMultiBodyLinkCollider>(m.mb.get(), i);
    c->setCollisionShape(link_shape);
    m.world.addCollisionObject(c.get(), kRobotGroup, 0);
    m.mb->getLink(i).m_collider = c.get();
    m.colliders.push_back(std::move(c));
  }
  if (m.has_tool_link) {
    auto c = std::make_unique<btMultiBodyLinkCollider>(m.mb.get(), n);
    c->setCollisionShape(link_shape);
    m.world.addCollisionObject(c.get(), kRobotGroup, 0);
    m.mb->getLink(n).m_collider = c.get();
    m.colliders.push_back(std::move(c));
    for (int k = 0; k < parts; ++k) {
      const CapsuleSpec& cs = options_.tool->colliders[k];
      auto cap = std::make_unique<btCapsuleShape>(cs.radius_m, (cs.b_m - cs.a_m).norm());
      auto pc = std::make_unique<btMultiBodyLinkCollider>(m.mb.get(), n + 1 + k);
      pc->setCollisionShape(cap.get());
      pc->setFriction(co.probe_friction);
      pc->setRestitution(0.0);
      pc->setContactStiffnessAndDamping(co.stiffness_N_per_m, co.damping_N_s_per_m);
      m.world.addCollisionObject(pc.get(), kProbeGroup, kBarGroup);
      m.mb->getLink(n + 1 + k).m_collider = pc.get();
      m.probe_colliders.push_back(pc.get());
      m.colliders.push_back(std::move(pc));
      m.shapes.push_back(std::move(cap));
    }
  }

  // --- friction, limits --------------------------------------------------------------------
  // The drives apply their torque with addJointTorque (Bullet clears it after every step).
  // In 3.24 that corrupts Bullet's joint feedback (docs/simulation.md §5); the sensor does not
  // use joint feedback, and this saves a solver row per joint over velocity motors.
  for (int i = 0; i < n; ++i) {
    m.frictions.push_back(nullptr);
    if (m.fc[i] > 0.0) {
      // Coulomb friction: a motor driving the joint to rest, its impulse bound set each step
      // (see scene.hpp and step()).
      auto fr = std::make_unique<btMultiBodyJointMotor>(m.mb.get(), i, 0.0, 0.0);
      m.frictions.back() = fr.get();
      m.world.addMultiBodyConstraint(fr.get());
      m.constraints.push_back(std::move(fr));
    }
    const auto& l = joints[i].limits;
    m.limits.emplace_back();
    m.limit_active.push_back(false);
    if (std::isfinite(l.lower) || std::isfinite(l.upper)) {
      const double lo = std::isfinite(l.lower) ? l.lower : -1e9;
      const double hi = std::isfinite(l.upper) ? l.upper : 1e9;
      m.limits.back() = std::make_unique<btMultiBodyJointLimitConstraint>(m.mb.get(), i, lo, hi);
    }
  }

  // --- the bar ----------------------------------------------------------------------------
  if (options_.bar) {
    m.bar.emplace(*options_.bar, options_.bar_geometry);
    auto compound = std::make_unique<btCompoundShape>(true, static_cast<int>(m.bar->chain().size()));
    const auto& chain = m.bar->chain();
    const double r = m.bar->radius_m();
    for (std::size_t k = 0; k + 1 < chain.size(); ++k) {
      const Eigen::Vector3d e = chain[k + 1] - chain[k];
      const double len = e.norm();
      auto cap = std::make_unique<btCapsuleShape>(r, len);
      Eigen::Isometry3d child = Eigen::Isometry3d::Identity();
      child.linear() = rotation_y_to(e / len);
      child.translation() = 0.5 * (chain[k] + chain[k + 1]);
      compound->addChildShape(bt(child), cap.get());
      m.shapes.push_back(std::move(cap));
    }
    m.bar_object = std::make_unique<btCollisionObject>();
    m.bar_object->setCollisionShape(compound.get());
    m.bar_object->setWorldTransform(btTransform::getIdentity());
    m.bar_object->setCollisionFlags(m.bar_object->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
    m.bar_object->setFriction(m.bar->friction());
    m.bar_object->setRestitution(0.0);
    m.bar_object->setContactStiffnessAndDamping(co.stiffness_N_per_m, co.damping_N_s_per_m);
    m.world.addCollisionObject(m.bar_object.get(), kBarGroup, kProbeGroup);
    m.shapes.push_back(std::move(compound));
  }

  if (options_.tool && options_.tool->sensor) m.jr3.emplace(options_.tool->sensor->jr3);
  tau_raw_ = Eigen::VectorXd::Zero(n);
  applied_tau_ = Eigen::VectorXd::Zero(n);
  reset(options_.initial_q);
  if (m.jr3) {
    // The sensor has been on for a long time: filters settled on the resting wrench, and a
    // valid sample has already been published.
    m.jr3->advance(true_wrench_, 0.0);
    m.jr3->latch();
    m.jr3->latch();
  }
}

Scene::~Scene() = default;

int Scene::dof() const { return options_.robot.dof(); }
const engine::RigidBodyModel& Scene::model() const { return impl_->model; }
const BarGeometry* Scene::bar() const { return impl_->bar ? &*impl_->bar : nullptr; }
const ServoFlags& Scene::servo_flags() const { return impl_->servo.flags(); }
const VelocityServo& Scene::velocity_servo() const { return impl_->velocity_servo; }
bool Scene::has_sensor() const { return impl_->jr3.has_value(); }

const Jr3Sample& Scene::sensor_sample() const {
  if (!impl_->jr3) throw std::logic_error("Scene::sensor_sample: the scene has no sensor");
  return impl_->jr3->published();
}

void Scene::reset(const Eigen::VectorXd& q, const Eigen::VectorXd& qd_in) {
  const int n = dof();
  const Eigen::VectorXd qd = qd_in.size() == 0 ? Eigen::VectorXd::Zero(n) : qd_in;
  if (q.size() != n || qd.size() != n || !q.allFinite() || !qd.allFinite()) {
    throw std::invalid_argument("Scene::reset: q and qd must have dof finite entries");
  }
  Impl& m = *impl_;
  for (int i = 0; i < n; ++i) {
    m.mb->setJointPos(i, q[i]);
    m.mb->setJointVel(i, qd[i]);
  }
  m.mb->clearForcesAndTorques();
  m.mb->clearConstraintForces();
  // Collider poses are only valid after forward kinematics (docs/simulation.md §2).
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  world_to_local.resize(m.mb->getNumLinks() + 1);
  local_origin.resize(m.mb->getNumLinks() + 1);
  m.mb->forwardKinematics(world_to_local, local_origin);
  m.mb->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
  m.servo.reset(q, time_s_);
  m.velocity_servo.reset(q, qd);
  mode_ = DriveMode::kServo;
  m.have_prev_velocity = false;
  contacts_.clear();
  // Resting wrench on the sensor (no contacts, no motion).
  if (m.jr3) {
    const Eigen::Isometry3d tool = tool_pose();
    const Eigen::Isometry3d s = tool * options_.tool->sensor->frame;
    const engine::Payload& ts = options_.tool->sensor->tool_side;
    const Eigen::Vector3d g = options_.robot.gravity_m_s2;
    const Eigen::Vector3d c = tool * ts.com_m;
    const Eigen::Vector3d f = ts.mass_kg * g;
    true_wrench_.force_N = s.linear().transpose() * f;
    true_wrench_.torque_N_m = s.linear().transpose() * (c - s.translation()).cross(f);
  }
}

void Scene::set_references(const ServoReference& reference) {
  impl_->servo.set_reference(reference, time_s_);
  mode_ = DriveMode::kServo;
}

void Scene::set_velocity_reference(const Eigen::VectorXd& u_rad_s) {
  if (mode_ != DriveMode::kVelocityReference) {
    // Entering the mode: the reference model starts from where the joints are.
    impl_->velocity_servo.reset(q(), qd());
  }
  impl_->velocity_servo.set_reference(u_rad_s, q());
  mode_ = DriveMode::kVelocityReference;
}

void Scene::set_torques(const Eigen::VectorXd& tau) {
  if (tau.size() != dof() || !tau.allFinite()) {
    throw std::invalid_argument("Scene::set_torques: tau must have dof finite entries");
  }
  tau_raw_ = tau;
  mode_ = DriveMode::kTorque;
}

Eigen::VectorXd Scene::q() const {
  Eigen::VectorXd out(dof());
  for (int i = 0; i < dof(); ++i) out[i] = impl_->mb->getJointPos(i);
  return out;
}

Eigen::VectorXd Scene::qd() const {
  Eigen::VectorXd out(dof());
  for (int i = 0; i < dof(); ++i) out[i] = impl_->mb->getJointVel(i);
  return out;
}

std::vector<bool> Scene::at_position_limit() const {
  std::vector<bool> out(dof());
  const Eigen::VectorXd qn = q();
  for (int i = 0; i < dof(); ++i) {
    const auto& l = options_.robot.joints[i].limits;
    out[i] = qn[i] <= l.lower + 1e-6 || qn[i] >= l.upper - 1e-6;
  }
  return out;
}

Eigen::Isometry3d Scene::tool_pose() const { return impl_->model.tool_pose(q()); }

std::vector<Eigen::Isometry3d> Scene::bullet_link_frames() const {
  std::vector<Eigen::Isometry3d> out;
  const std::size_t count = static_cast<std::size_t>(dof()) + (impl_->has_tool_link ? 1 : 0);
  for (std::size_t i = 0; i < count; ++i) out.push_back(eig(impl_->colliders[i]->getWorldTransform()));
  return out;
}

void Scene::step() {
  Impl& m = *impl_;
  const int n = dof();
  const Eigen::VectorXd qn = q();
  const Eigen::VectorXd qdn = qd();
  if (mode_ == DriveMode::kServo) {
    applied_tau_ = m.servo.update(time_s_, qn, qdn);
  } else if (mode_ == DriveMode::kVelocityReference) {
    applied_tau_ = m.velocity_servo.update(qn, qdn);
  } else {
    for (int i = 0; i < n; ++i) {
      const auto& l = options_.robot.joints[i].limits;
      applied_tau_[i] = std::clamp(tau_raw_[i], l.torque_min, l.torque_max);
    }
  }
  const double dt = options_.step_s;
  for (int i = 0; i < n; ++i) {
    m.mb->addJointTorque(i, applied_tau_[i] - m.fv[i] * qdn[i]);  // viscous friction, explicit
    if (m.limits[i]) {
      const auto& l = options_.robot.joints[i].limits;
      const double room = std::min(qn[i] - l.lower, l.upper - qn[i]);
      if (!m.limit_active[i] && room < kLimitMargin) {
        m.world.addMultiBodyConstraint(m.limits[i].get());
        m.limit_active[i] = true;
      } else if (m.limit_active[i] && room > 2.0 * kLimitMargin) {
        m.world.removeMultiBodyConstraint(m.limits[i].get());
        m.limit_active[i] = false;
      }
    }
    if (m.frictions[i] != nullptr) {
      // |tau_f| <= Fc tanh(|qd| / v_s): the smooth Coulomb law of irb140.json, with the bound
      // taken at the step's start velocity (explicit) and the direction implicit.
      m.frictions[i]->setVelocityTarget(0.0, 1.0);
      m.frictions[i]->setMaxAppliedImpulse(m.fc[i] * std::tanh(std::abs(qdn[i]) / options_.friction_smoothing_rad_s) * dt);
    }
  }
  // Exactly one internal step of dt per call (maxSubSteps = 0: no interpolation).
  m.world.stepSimulation(dt, 0, dt);
  ++steps_;
  time_s_ = static_cast<double>(steps_) * dt;
  compute_contacts_and_sensor();
}

void Scene::step_control_period() {
  for (int k = 0; k < options_.control_period_steps; ++k) step();
}

void Scene::compute_contacts_and_sensor() {
  Impl& m = *impl_;
  const double dt = options_.step_s;
  contacts_.clear();
  const bool need_pose = !m.probe_colliders.empty() || m.jr3.has_value();
  if (!need_pose) return;
  const Eigen::VectorXd qn = q();
  const Eigen::Isometry3d tool = m.model.tool_pose(qn);
  if (!m.probe_colliders.empty()) {
    const int manifolds = m.dispatcher.getNumManifolds();
    for (int k = 0; k < manifolds; ++k) {
      const btPersistentManifold* pm = m.dispatcher.getManifoldByIndexInternal(k);
      const int part0 = m.probe_part(pm->getBody0());
      const int part1 = part0 >= 0 ? -1 : m.probe_part(pm->getBody1());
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
        if (c.normal_force_N > 0.0 || f.squaredNorm() > 0.0) contacts_.push_back(c);
      }
    }
  }
  if (!m.jr3) return;
  // True wrench on the sensor: Newton-Euler of the tool-side body (docs/simulation.md §5),
  // never Bullet's joint feedback. The load the tool side puts on the sensor equals the
  // external forces on it (contacts, gravity) minus its rate of change of momentum.
  const SensorMount& mount = *options_.tool->sensor;
  const Eigen::Isometry3d s = tool * mount.frame;
  const Eigen::Vector3d o = s.translation();
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (const ProbeContact& c : contacts_) {
    f += c.force_N;
    t += (c.point_m - o).cross(c.force_N);
  }
  const engine::Payload& ts = mount.tool_side;
  const Eigen::Vector3d com = tool * ts.com_m;
  const Eigen::Matrix3d inertia = tool.linear() * ts.inertia_kg_m2 * tool.linear().transpose();
  m.model.jacobian(qn, m.jac);
  const Eigen::VectorXd qdn = qd();
  const Eigen::Vector3d w = m.jac.bottomRows<3>() * qdn;
  const Eigen::Vector3d v = m.jac.topRows<3>() * qdn + w.cross(com - tool.translation());
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), alpha = Eigen::Vector3d::Zero();
  if (m.have_prev_velocity) {
    a = (v - m.prev_v) / dt;
    alpha = (w - m.prev_w) / dt;
  }
  m.prev_v = v;
  m.prev_w = w;
  m.have_prev_velocity = true;
  const Eigen::Vector3d body_force = ts.mass_kg * (options_.robot.gravity_m_s2 - a);
  f += body_force;
  t += (com - o).cross(body_force) - (inertia * alpha + w.cross(inertia * w));
  true_wrench_.force_N = s.linear().transpose() * f;
  true_wrench_.torque_N_m = s.linear().transpose() * t;
  m.jr3->advance(true_wrench_, dt);
  if (steps_ % options_.control_period_steps == 0) m.jr3->latch();
}

}  // namespace optrack::sim
