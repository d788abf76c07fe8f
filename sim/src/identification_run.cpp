#include "optrack/sim/identification_run.hpp"

#include "optrack/engine/path.hpp"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::sim {

namespace {

Eigen::Vector3d horizontal(const Eigen::Vector3d& v, const Eigen::Vector3d& up) { return v - v.dot(up) * up; }

// CPU time of the calling thread [s] (POSIX; the simulation runs on one thread).
double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (na == 0.0 || nb == 0.0) return 0.0;
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Ground truth of one TCP pose against the simulated bar.
struct Truth {
  double lateral = 0.0, vertical = 0.0, orientation = 0.0, s = 0.0;
};

Truth truth_of(const BarGeometry& bar, const Eigen::Isometry3d& tcp, const Eigen::Vector3d& up,
               double stick_radius, double nominal_radius) {
  Truth t;
  const BarClosest c = bar.closest(tcp.translation());
  const Eigen::Vector3d d = tcp.translation() - c.point;
  const double vert = d.dot(up);
  const Eigen::Vector3d d_lat = d - vert * up;
  const double lat = d_lat.norm();
  t.lateral = lat - (bar.radius_m() + stick_radius);
  t.vertical = vert - (nominal_radius - bar.radius_m());
  t.s = c.s_m;
  const Eigen::Vector3d arm = horizontal(tcp.linear().col(0), up);
  Eigen::Vector3d inward = horizontal(up.cross(bar.smooth_tangent_at(c.s_m)), up);
  if (lat > 0.0 && arm.norm() > 0.0 && inward.norm() > 0.0) {
    // The smooth curve's inward normal (the chain's own turns by a segment angle at each
    // joint), on the side where the probe is.
    inward.normalize();
    if (inward.dot(-d_lat) < 0.0) inward = -inward;
    const Eigen::Vector3d a = arm.normalized();
    t.orientation = std::atan2(a.cross(inward).dot(up), a.dot(inward));
  }
  return t;
}

// Seeds for the start pose: elbow up, flange down, the probe's arm along the search direction.
std::vector<Eigen::VectorXd> ik_seeds(const Eigen::Vector3d& p, int dof) {
  std::vector<Eigen::VectorXd> seeds;
  const double q1 = std::atan2(p.y(), p.x());
  for (const double q6 : {std::numbers::pi, -std::numbers::pi, 0.0}) {
    for (const double q23 : {0.3, 0.0, 0.6}) {
      Eigen::VectorXd s = Eigen::VectorXd::Zero(dof);
      if (dof >= 6) {
        s << q1, q23, q23, 0.0, std::numbers::pi / 2 - 2.0 * q23, q6;
      }
      seeds.push_back(s);
    }
  }
  return seeds;
}

// The embedded cell as the force loop's robot: one step() is one control period of physics
// steps, with the probe's contact forces accumulated for the ground truth.
class CellRobot final : public engine::ForceRobot {
 public:
  explicit CellRobot(SceneOptions so) : scene_(std::move(so)) { refresh(); }
  int dof() const override { return scene_.dof(); }
  double period_s() const override { return scene_.options().step_s * scene_.options().control_period_steps; }
  double time_s() const override { return scene_.time_s(); }
  const Eigen::VectorXd& q() const override { return q_; }
  const Eigen::VectorXd& qd() const override { return qd_; }
  const engine::Wrench& wrench() const override { return scene_.sensor_sample().wrench; }
  bool wrench_saturated() const override { return scene_.sensor_sample().any_saturated(); }
  void command(const Eigen::VectorXd& q_ref, const Eigen::VectorXd& qd_ref) override {
    scene_.set_references({q_ref, qd_ref, {}});
  }
  void step() override {
    acc_normal = acc_vertical = 0.0;
    acc_dir.setZero();
    acc_n = 0;
    for (int k = 0; k < scene_.options().control_period_steps; ++k) {
      scene_.step();
      for (const ProbeContact& c : scene_.probe_contacts()) {
        if (c.part == 0) {
          acc_normal += c.normal_force_N;
          acc_dir += c.normal_force_N * c.normal;
        } else if (c.part == 1) {
          acc_vertical += c.normal_force_N;
        }
      }
      ++acc_n;
    }
    refresh();
  }
  const BarGeometry& bar() const { return *scene_.bar(); }
  // The contacts of the last period (the ground truth of the sample taken after it).
  double acc_normal = 0.0, acc_vertical = 0.0;
  Eigen::Vector3d acc_dir = Eigen::Vector3d::Zero();
  int acc_n = 0;

 private:
  void refresh() {
    q_ = scene_.q();
    qd_ = scene_.qd();
  }
  Scene scene_;
  Eigen::VectorXd q_, qd_;
};

}  // namespace

IdentificationCell identification_cell(const engine::RobotDescription& robot, const IdentificationRunOptions& opt) {
  IdentificationCell cell;
  const ProbeTool probe = make_probe_tool(opt.probe);
  const BarGeometry bar(opt.bar, opt.bar_geometry);
  const Eigen::Vector3d up = -robot.gravity_m_s2.normalized();
  cell.approach = opt.bar.approach ? *opt.bar.approach
                                   : derived_approach(bar, probe.geometry.stick_radius_m, probe.geometry.nominal_bar_radius_m);
  const BarApproach& approach = cell.approach;
  const engine::RigidBodyModel model(robot, probe.total);
  Eigen::Vector3d x = horizontal(approach.search_direction, up);
  if (x.norm() < 1e-9) throw std::invalid_argument("approach/search_direction: must not be vertical");
  x.normalize();
  const Eigen::Vector3d z = -up;
  Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
  target.linear().col(0) = x;
  target.linear().col(1) = z.cross(x);
  target.linear().col(2) = z;
  target.translation() = approach.start_m;
  for (const Eigen::VectorXd& seed : ik_seeds(approach.start_m, robot.dof())) {
    const engine::IkResult ik = engine::inverse_kinematics(model, probe.tcp, target, seed);
    if (ik.converged) {
      cell.start_q = ik.q;
      break;
    }
  }
  SceneOptions& so = cell.scene;
  so.robot = robot;
  if (cell.start_q) so.initial_q = *cell.start_q;
  Jr3Options jr3 = opt.sensor;
  jr3.seed = opt.seed;
  so.tool = probe_tool_options(probe, jr3);
  so.bar = opt.bar;
  so.bar_geometry = opt.bar_geometry;
  so.servo = opt.servo;
  so.contact = opt.contact;
  so.joint_friction = opt.joint_friction;
  return cell;
}

IdentificationResult run_identification(const engine::RobotDescription& robot, const IdentificationRunOptions& opt) {
  robot.validate();
  if (!(opt.normal_force_N > 0.0) || !(opt.vertical_force_N > 0.0) || !(opt.speed_m_s > 0.0)) {
    throw std::invalid_argument("IdentificationRunOptions: forces and speed must be > 0");
  }
  if (!(opt.path_period_s > 0.0) || !(opt.path_smoothing_s >= 0.0) || !(opt.max_sim_time_s > 0.0) ||
      !(std::isfinite(opt.path_fit_smoothing) && opt.path_fit_smoothing >= 0.0) || opt.path_samples < 0) {
    throw std::invalid_argument(
        "IdentificationRunOptions: path_period_s > 0, path_smoothing_s >= 0, max_sim_time_s > 0, "
        "path_fit_smoothing >= 0, path_samples >= 0");
  }
  IdentificationResult result;
  const ProbeTool probe = make_probe_tool(opt.probe);
  const BarGeometry bar(opt.bar, opt.bar_geometry);
  const Eigen::Vector3d up = -robot.gravity_m_s2.normalized();
  const double r_stick = probe.geometry.stick_radius_m;
  const double r_nominal = probe.geometry.nominal_bar_radius_m;
  IdentificationCell cell = identification_cell(robot, opt);
  result.approach = cell.approach;
  const BarApproach& approach = result.approach;
  const engine::RigidBodyModel model(robot, probe.total);
  if (!cell.start_q) {
    result.status = engine::IdentificationStatus::kStartUnreachable;
    result.message = "no joint configuration reaches the approach start";
    return result;
  }
  result.start_q = *cell.start_q;

  // --- the robot: the embedded cell, or the caller's (over EGM) at the approach start ---
  const SceneOptions so = cell.scene;
  std::unique_ptr<CellRobot> embedded;
  engine::ForceRobot* bot = nullptr;
  if (opt.robot) {
    std::string refusal;
    bot = opt.robot(result.start_q, refusal);
    if (bot == nullptr) {
      result.status = engine::IdentificationStatus::kStopped;
      result.robot_refusal = refusal.empty() ? std::string("refused") : refusal;
      result.message = "the robot refused to move: " + result.robot_refusal;
      return result;
    }
    if (bot->dof() != robot.dof() || std::abs(bot->period_s() - so.step_s * so.control_period_steps) > 1e-9) {
      throw std::invalid_argument("IdentificationRunOptions::robot: its joints or control period are not the cell's");
    }
  } else {
    embedded = std::make_unique<CellRobot>(so);
    bot = embedded.get();
  }
  const BarGeometry& truth_bar = embedded ? embedded->bar() : bar;
  const double t_begin = bot->time_s();

  // --- the controller ---
  engine::IdentificationOptions co = opt.controller;
  co.sensor_in_tool = probe.sensor_frame;
  co.tcp_in_tool = probe.tcp;
  co.stick_radius_m = r_stick;
  co.search_direction = approach.search_direction;
  co.up = up;
  co.slide_direction = approach.slide_direction;
  co.normal_force_N = opt.normal_force_N;
  co.vertical_force_N = opt.vertical_force_N;
  co.speed_m_s = opt.speed_m_s;
  co.period_s = so.step_s * so.control_period_steps;
  engine::IdentificationController ctl(model, co);

  // --- the loop ---
  std::vector<IdentificationSample> samples;
  double slide_start = -1.0, slide_end = -1.0;
  const auto wall0 = std::chrono::steady_clock::now();
  const double cpu0 = thread_cpu_s();
  bool stopped = false;
  // Supervision against the bar (IdentificationSupervision): the status and why, once it failed.
  std::optional<engine::IdentificationStatus> supervised;
  std::string supervised_why;
  std::optional<double> orientation_at_contact;
  const IdentificationSupervision& sup = opt.supervision;
  if (!(sup.max_off_bar_m > 0.0) || !(sup.max_orientation_error_rad > 0.0)) {
    throw std::invalid_argument("IdentificationRunOptions::supervision: bounds must be > 0");
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  while (!ctl.done() && bot->time_s() - t_begin < opt.max_sim_time_s) {
    const Eigen::VectorXd q = bot->q();
    const double t_now = bot->time_s() - t_begin;
    const engine::IdentificationCommand& cmd = ctl.update(q, bot->wrench(), bot->wrench_saturated());
    const engine::IdentificationTelemetry& tel = ctl.telemetry();
    // From first contact on (settle, slide) the probe must stay at the bar.
    std::optional<Truth> truth;
    if (tel.phase == engine::IdentificationPhase::kSettle || tel.phase == engine::IdentificationPhase::kSlide) {
      truth = truth_of(truth_bar, tel.tcp, up, r_stick, r_nominal);
      // Off the bar: the TCP's distance from the bar's axis (its nearest point, an end's too:
      // riding round an end cap is on the bar) against the touching distance, bar radius plus
      // stick radius. The orientation only where the bar has a side (not round its ends, where
      // the nearest point is the end and its "normal" turns with the probe).
      const double reach = truth_bar.radius_m() + r_stick;
      const double off = std::abs(std::hypot(truth->lateral + reach, truth->vertical) - reach);
      const bool interior = truth->s > reach && truth->s < truth_bar.length_m() - reach;
      if (!orientation_at_contact) orientation_at_contact = std::abs(truth->orientation);
      char why[240] = "";
      if (off > sup.max_off_bar_m) {
        supervised = engine::IdentificationStatus::kProbeOffBar;
        std::snprintf(why, sizeof why,
                      "the probe left the bar at t = %.3f s: %.4g m from touching it (%.4g m sideways, %.4g m "
                      "vertically; bound %.3g m)",
                      t_now, off, truth->lateral, truth->vertical, sup.max_off_bar_m);
      } else if (interior && std::abs(truth->orientation) > *orientation_at_contact + sup.max_orientation_error_rad) {
        supervised = engine::IdentificationStatus::kOrientationOff;
        std::snprintf(why, sizeof why,
                      "the probe turned away from the bar's normal at t = %.3f s: %.3f rad, %.3f rad at first "
                      "contact (bound %.3g rad more)",
                      t_now, truth->orientation, *orientation_at_contact, sup.max_orientation_error_rad);
      }
      if (supervised) {
        supervised_why = why;
        break;  // this period's reference is not sent: the robot holds where it is
      }
    }
    if (tel.log_sample) {
      if (slide_start < 0.0) slide_start = t_now;
      slide_end = t_now;
      IdentificationSample smp;
      smp.t_s = t_now;
      smp.q = q;
      smp.tcp_m = tel.tcp.translation();
      smp.tcp_rotation = Eigen::Quaterniond(tel.tcp.linear());
      smp.measured_force_N = tel.force_N;
      smp.measured_normal_N = tel.normal_force_N;
      smp.measured_vertical_N = tel.vertical_force_N;
      const Truth tr = truth ? *truth : truth_of(truth_bar, tel.tcp, up, r_stick, r_nominal);
      smp.lateral_deviation_m = tr.lateral;
      smp.vertical_deviation_m = tr.vertical;
      smp.orientation_error_rad = tr.orientation;
      smp.s_on_bar_m = tr.s;
      if (embedded) {
        if (embedded->acc_n > 0) {
          smp.true_normal_N = embedded->acc_normal / embedded->acc_n;
          smp.true_vertical_N = embedded->acc_vertical / embedded->acc_n;
        }
        const Eigen::Vector3d true_dir = horizontal(embedded->acc_dir, up);
        smp.measured_normal_angle_rad = angle_between(tel.planar_force_N, true_dir);
        smp.corrected_normal_angle_rad = angle_between(tel.normal_dir, true_dir);
      } else {  // the contact forces are the simulation's to know
        smp.true_normal_N = smp.true_vertical_N = nan;
        smp.measured_normal_angle_rad = smp.corrected_normal_angle_rad = nan;
      }
      samples.push_back(std::move(smp));
    }
    bot->command(cmd.q_ref, cmd.qd_ref);
    bot->step();
    if (const auto fault = bot->fault()) {
      result.robot_fault = *fault;
      stopped = true;
      break;
    }
    if (opt.observer &&
        !opt.observer(IdentificationProgress{bot->time_s() - t_begin, bot->q(), bot->qd(), truth_bar.length_m()}, tel)) {
      stopped = true;
      break;
    }
  }
  if (!embedded) bot->release();  // the caller's robot outlives the run: left holding where it is
  const auto wall1 = std::chrono::steady_clock::now();
  const double cpu1 = thread_cpu_s();
  result.status = ctl.done() ? ctl.status() : engine::IdentificationStatus::kSlideLimit;
  if (!ctl.done()) result.message = "max_sim_time_s reached";
  if (supervised) {
    result.status = *supervised;
    result.message = supervised_why;
  } else if (ctl.done() && ctl.status() == engine::IdentificationStatus::kContactLost) {
    char msg[200];
    std::snprintf(msg, sizeof msg,
                  "the contact was lost at t = %.3f s: a contact force below %.0f %% of its reference for %.3g s "
                  "after first contact",
                  bot->time_s() - t_begin, 100.0 * co.end_force_fraction, co.contact_lost_s);
    result.message = msg;
  } else if (ctl.done() && ctl.status() == engine::IdentificationStatus::kOrientationOff) {
    char msg[200];
    std::snprintf(msg, sizeof msg, "the tool tilted more than %.3g rad from its orientation at rest (t = %.3f s)",
                  co.max_tilt_rad, bot->time_s() - t_begin);
    result.message = msg;
  }
  if (stopped) {
    result.status = engine::IdentificationStatus::kStopped;
    result.message = !result.robot_fault.empty()
                         ? "robot fault: " + result.robot_fault
                         : "stopped by its caller at t = " + std::to_string(bot->time_s() - t_begin) + " s";
  }
  if (result.status == engine::IdentificationStatus::kCompleted) {
    // Drop the samples taken while the end was being detected (the probe was leaving).
    const auto trim = static_cast<std::size_t>(std::min<std::size_t>(ctl.end_trim_samples(), samples.size()));
    samples.resize(samples.size() - trim);
  }

  // --- figures ---
  IdentificationFigures& fig = result.figures;
  fig.sim_time_s = bot->time_s() - t_begin;
  fig.wall_time_s = std::chrono::duration<double>(wall1 - wall0).count();
  fig.realtime_factor = fig.wall_time_s > 0.0 ? fig.sim_time_s / fig.wall_time_s : 0.0;
  fig.cpu_time_s = cpu1 - cpu0;
  fig.cpu_realtime_factor = fig.cpu_time_s > 0.0 ? fig.sim_time_s / fig.cpu_time_s : 0.0;
  fig.slide_time_s = slide_start >= 0.0 ? slide_end - slide_start : 0.0;
  fig.bar_length_m = truth_bar.length_m();
  fig.samples = static_cast<int>(samples.size());
  if (!samples.empty()) {
    double sum_lat2 = 0.0, sum_v2 = 0.0, sum_en2 = 0.0, sum_ev2 = 0.0, sum_o2 = 0.0;
    double sum_fa = 0.0, sum_ca = 0.0;
    int within = 0, within_meas = 0, within_v = 0;
    for (const IdentificationSample& s : samples) {
      sum_lat2 += s.lateral_deviation_m * s.lateral_deviation_m;
      fig.raw_max_deviation_m = std::max(fig.raw_max_deviation_m, std::abs(s.lateral_deviation_m));
      sum_v2 += s.vertical_deviation_m * s.vertical_deviation_m;
      const double en = s.true_normal_N - opt.normal_force_N;
      const double ev = s.true_vertical_N - opt.vertical_force_N;
      sum_en2 += en * en;
      sum_ev2 += ev * ev;
      within += std::abs(en) <= 0.1 * opt.normal_force_N ? 1 : 0;
      within_v += std::abs(ev) <= 0.1 * opt.vertical_force_N ? 1 : 0;
      within_meas += std::abs(s.measured_normal_N - opt.normal_force_N) <= 0.1 * opt.normal_force_N ? 1 : 0;
      fig.orientation_max_error_rad = std::max(fig.orientation_max_error_rad, std::abs(s.orientation_error_rad));
      sum_o2 += s.orientation_error_rad * s.orientation_error_rad;
      sum_fa += s.measured_normal_angle_rad;
      sum_ca += s.corrected_normal_angle_rad;
      fig.friction_angle_max_rad = std::max(fig.friction_angle_max_rad, s.measured_normal_angle_rad);
      fig.corrected_angle_max_rad = std::max(fig.corrected_angle_max_rad, s.corrected_normal_angle_rad);
    }
    const double n = static_cast<double>(samples.size());
    fig.raw_rms_deviation_m = std::sqrt(sum_lat2 / n);
    fig.vertical_rms_deviation_m = std::sqrt(sum_v2 / n);
    fig.normal_force_rms_error_N = std::sqrt(sum_en2 / n);
    fig.vertical_force_rms_error_N = std::sqrt(sum_ev2 / n);
    fig.force_within_10pct_fraction = within / n;
    fig.measured_force_within_10pct_fraction = within_meas / n;
    fig.vertical_force_within_10pct_fraction = within_v / n;
    fig.orientation_rms_error_rad = std::sqrt(sum_o2 / n);
    fig.friction_angle_mean_rad = sum_fa / n;
    fig.corrected_angle_mean_rad = sum_ca / n;
  }

  if (!embedded) {
    // Over another robot the contact forces are unknown: their figures are not 0, they are
    // not measured (the measured force's own figure stays).
    for (double* f : {&fig.force_within_10pct_fraction, &fig.vertical_force_within_10pct_fraction,
                      &fig.normal_force_rms_error_N, &fig.vertical_force_rms_error_N, &fig.friction_angle_mean_rad,
                      &fig.friction_angle_max_rad, &fig.corrected_angle_mean_rad, &fig.corrected_angle_max_rad}) {
      *f = nan;
    }
  }

  // --- the identified path: smoothed, decimated joint samples ---
  result.path.name = opt.name;
  result.path.source = "identification:" + opt.bar.name;
  if (!stopped && samples.size() >= 4) {
    const int dof = robot.dof();
    const double period = co.period_s;
    Eigen::MatrixXd raw(static_cast<Eigen::Index>(samples.size()), dof);
    for (std::size_t i = 0; i < samples.size(); ++i) raw.row(static_cast<Eigen::Index>(i)) = samples[i].q.transpose();
    const int half = static_cast<int>(std::lround(opt.path_smoothing_s / period));
    const Eigen::MatrixXd smooth = engine::smooth_samples(raw, half);
    int every = std::max(1, static_cast<int>(std::lround(opt.path_period_s / period)));
    // A short slide keeps at least 4 rows (a path needs 4 samples): a finer spacing then.
    every = std::min<int>(every, std::max<int>(1, static_cast<int>((smooth.rows() - 1) / 3)));
    std::vector<Eigen::Index> rows;
    for (Eigen::Index i = 0; i < smooth.rows(); i += every) rows.push_back(i);
    if (rows.back() != smooth.rows() - 1) rows.push_back(smooth.rows() - 1);
    const double t0 = samples.front().t_s;
    std::vector<double> t_dec;
    Eigen::MatrixXd q_dec(static_cast<Eigen::Index>(rows.size()), dof);
    for (std::size_t k = 0; k < rows.size(); ++k) {
      q_dec.row(static_cast<Eigen::Index>(k)) = smooth.row(rows[k]);
      t_dec.push_back(samples[static_cast<std::size_t>(rows[k])].t_s - t0);
    }
    if (opt.path_fit_smoothing > 0.0 && rows.size() >= 4) {
      // Measured joint samples carry noise of a few µrad; an interpolating spline through
      // them turns that into f'' noise of order noise / ds^2, far above the path's own
      // curvature, and the time-optimal profile then follows the noise (a jagged maximum-
      // velocity curve, a plan no controller can track). A smoothing spline removes it; the
      // path is stored as samples of that spline, so every consumer fits the same curve.
      const engine::JointPath fitted =
          engine::JointPath::fit(t_dec, q_dec, engine::PathFitOptions{opt.path_fit_smoothing});
      const int n_out = opt.path_samples > 0 ? std::max(4, opt.path_samples) : static_cast<int>(rows.size());
      const double duration = t_dec.back();
      result.path.q.resize(n_out, dof);
      engine::PathPoint pp;
      for (int k = 0; k < n_out; ++k) {
        const double sk = static_cast<double>(k) / (n_out - 1);
        fitted.evaluate(sk, pp);
        result.path.q.row(k) = pp.q.transpose();
        result.path.t.push_back(sk * duration);
      }
    } else {
      result.path.q = q_dec;
      result.path.t = t_dec;
    }
    const auto n_path = static_cast<std::size_t>(result.path.q.rows());
    double sum2 = 0.0, smin = truth_bar.length_m(), smax = 0.0;
    for (std::size_t k = 0; k < n_path; ++k) {
      const Eigen::Isometry3d tcp = model.tool_pose(result.path.q.row(static_cast<Eigen::Index>(k)).transpose()) * probe.tcp;
      const Truth tr = truth_of(truth_bar, tcp, up, r_stick, r_nominal);
      sum2 += tr.lateral * tr.lateral;
      fig.max_deviation_m = std::max(fig.max_deviation_m, std::abs(tr.lateral));
      smin = std::min(smin, tr.s);
      smax = std::max(smax, tr.s);
    }
    fig.rms_deviation_m = std::sqrt(sum2 / static_cast<double>(n_path));
    fig.path_samples = static_cast<int>(n_path);
    fig.covered_from_m = smin;
    fig.covered_to_m = smax;
    fig.coverage = std::max(0.0, smax - smin) / truth_bar.length_m();
    // The controller takes a drop of the forces for the bar's end; a probe that lost the bar
    // on the way "completes" too (outside check oc12: 6.6 % of a bar through the robot's base).
    // Measured on the bar ahead of the approach start, the way the path went (the whole bar
    // from the derived approach, which starts 1 mm along it).
    if (result.status == engine::IdentificationStatus::kCompleted) {
      const double s0 = truth_bar.closest(approach.start_m).s_m;
      const double ahead = (smax - s0 >= s0 - smin) ? truth_bar.length_m() - s0 : s0;
      if (ahead > 0.0 && smax - smin < engine::kMinIdentificationCoverage * ahead) {
        char msg[240];
        std::snprintf(msg, sizeof msg,
                      "the path covers %.3g m of the %.3g m of bar ahead of the approach (%.1f %%), less "
                      "than %.0f %%: the probe lost the bar before its end",
                      smax - smin, ahead, 100.0 * (smax - smin) / ahead, 100.0 * engine::kMinIdentificationCoverage);
        result.status = engine::IdentificationStatus::kBarNotCovered;
        result.message = msg;
      }
    }
  } else if (result.status == engine::IdentificationStatus::kCompleted) {
    result.status = engine::IdentificationStatus::kSlideLimit;
    result.message = "the slide produced fewer than 4 samples";
  }
  if (opt.keep_samples) result.samples = std::move(samples);
  if (result.message.empty() && result.status != engine::IdentificationStatus::kCompleted) {
    result.message = std::string("identification ended with status ") + engine::to_string(result.status);
  }
  return result;
}

}  // namespace optrack::sim
