#include "optrack/sim/scene.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "bullet_world.hpp"
#include "optrack/engine/module_loader.hpp"

namespace optrack::sim {

namespace {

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

// The Bullet module, loaded once (bullet_world.hpp); throws if it cannot be loaded.
internal::CreateBulletWorldFn bullet_module() {
  static std::string load_error;
  static const auto fn = reinterpret_cast<internal::CreateBulletWorldFn>(
      engine::load_module_entry(internal::kBulletModuleFile, internal::kBulletModuleEntry, load_error));
  if (fn == nullptr) throw std::runtime_error("the simulation needs " + std::string(internal::kBulletModuleFile) + ": " + load_error);
  return fn;
}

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

  std::unique_ptr<internal::BulletWorld> world;
  engine::RigidBodyModel model;
  JointServo servo;
  VelocityServo velocity_servo;
  std::optional<BarGeometry> bar;
  std::optional<Jr3Sensor> jr3;
  bool has_tool_link = false;
  bool has_probe = false;
  // Tool-side body kinematics for the sensor's inertial term (finite differences).
  bool have_prev_velocity = false;
  Eigen::Vector3d prev_v = Eigen::Vector3d::Zero(), prev_w = Eigen::Vector3d::Zero();
  engine::Jacobian jac;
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
  m.has_tool_link = options_.tool && (tool_mass.mass_kg > 0.0 || !options_.tool->colliders.empty());
  const int parts = options_.tool ? static_cast<int>(options_.tool->colliders.size()) : 0;
  m.has_probe = m.has_tool_link && parts > 0;

  // The Bullet world as plain data (bullet_world.hpp), built by the module.
  internal::WorldSetup w;
  w.gravity_m_s2 = options_.robot.gravity_m_s2;
  w.step_s = options_.step_s;
  w.friction_smoothing_rad_s = options_.friction_smoothing_rad_s;
  w.contact = co;
  w.dof = n;
  w.has_tool_link = m.has_tool_link;
  for (int i = 0; i < n; ++i) {
    const auto& l = joints[i].limits;
    internal::JointSetup& js = w.joints.emplace_back();
    js.viscous = options_.joint_friction ? joints[i].friction.viscous : 0.0;
    js.coulomb = options_.joint_friction ? joints[i].friction.coulomb : 0.0;
    js.limited = std::isfinite(l.lower) || std::isfinite(l.upper);
    js.lower = l.lower;
    js.upper = l.upper;
  }

  // --- the multibody (docs/simulation.md §2) ----------------------------------------------
  // Each Bullet link frame sits on its link's principal axes at its centre of mass.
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
    internal::LinkSetup& l = w.links.emplace_back();
    l.revolute = true;
    l.parent = i - 1;
    l.mass_kg = j.link.mass_kg;
    l.inertia_kg_m2 = pr.d;
    l.rot_parent_to_this = (parent.p.transpose() * r0 * pr.p).transpose();
    l.axis = pr.p.transpose() * axis;
    l.parent_com_to_pivot_m = parent.p.transpose() * (j.origin.xyz_m - parent_com);
    l.pivot_to_com_m = pr.p.transpose() * j.link.com_m;
    parent = pr;
    parent_com = j.link.com_m;
  }
  if (m.has_tool_link) {
    const Eigen::Isometry3d tool = engine::to_isometry(options_.robot.tool);  // last link <- tool
    const Principal pt = principal_axes(tool_mass.inertia_kg_m2);
    const Eigen::Vector3d com_in_link = tool * tool_mass.com_m;
    internal::LinkSetup& l = w.links.emplace_back();
    l.revolute = false;
    l.parent = n - 1;
    l.mass_kg = tool_mass.mass_kg;
    l.inertia_kg_m2 = pt.d;
    l.rot_parent_to_this = (parent.p.transpose() * tool.linear() * pt.p).transpose();
    l.parent_com_to_pivot_m = parent.p.transpose() * (com_in_link - parent_com);
    // The probe parts, massless, on the tool link (bullet_world.cpp: one link per capsule).
    for (int k = 0; k < parts; ++k) {
      const CapsuleSpec& cs = options_.tool->colliders[k];
      const Eigen::Vector3d axis = cs.b_m - cs.a_m;
      const Eigen::Matrix3d r = axis.norm() > 0.0 ? rotation_y_to(axis.normalized()) : Eigen::Matrix3d::Identity();
      const Eigen::Vector3d mid = 0.5 * (cs.a_m + cs.b_m);
      internal::LinkSetup& p = w.links.emplace_back();
      p.revolute = false;
      p.parent = n;
      p.rot_parent_to_this = (pt.p.transpose() * r).transpose();
      p.parent_com_to_pivot_m = pt.p.transpose() * (mid - tool_mass.com_m);
      w.probe_parts.push_back({n + 1 + k, cs.radius_m, axis.norm()});
    }
  }

  // --- the bar ----------------------------------------------------------------------------
  if (options_.bar) {
    m.bar.emplace(*options_.bar, options_.bar_geometry);
    const auto& chain = m.bar->chain();
    for (std::size_t k = 0; k + 1 < chain.size(); ++k) {
      const Eigen::Vector3d e = chain[k + 1] - chain[k];
      const double len = e.norm();
      internal::WorldSetup::BarCapsule& c = w.bar_capsules.emplace_back();
      c.pose.linear() = rotation_y_to(e / len);
      c.pose.translation() = 0.5 * (chain[k] + chain[k + 1]);
      c.length_m = len;
    }
    w.bar_radius_m = m.bar->radius_m();
    w.bar_friction = m.bar->friction();
  }
  m.world = std::unique_ptr<internal::BulletWorld>(bullet_module()(w));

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
  m.world->reset(q, qd);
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
  return impl_->world->q();
}

Eigen::VectorXd Scene::qd() const {
  return impl_->world->qd();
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
  for (std::size_t i = 0; i < count; ++i) out.push_back(impl_->world->link_frame(static_cast<int>(i)));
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
  m.world->step(applied_tau_, qn, qdn);
  ++steps_;
  time_s_ = static_cast<double>(steps_) * options_.step_s;
  compute_contacts_and_sensor();
}

void Scene::step_control_period() {
  for (int k = 0; k < options_.control_period_steps; ++k) step();
}

void Scene::compute_contacts_and_sensor() {
  Impl& m = *impl_;
  const double dt = options_.step_s;
  contacts_.clear();
  const bool need_pose = m.has_probe || m.jr3.has_value();
  if (!need_pose) return;
  const Eigen::VectorXd qn = q();
  const Eigen::Isometry3d tool = m.model.tool_pose(qn);
  if (m.has_probe) m.world->probe_contacts(contacts_);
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
