// Tracking sessions through EGM over real UDP on 127.0.0.1 (issue 18): the simulated IRB140
// as the controller (egm::EgmPeer, its own thread, ephemeral ports), optrack's PVC as the
// sensor (sim::run_tracking_session with an egm::EgmRobotLink as its robot). The same plan is
// tracked in-process and through the protocol and the figures are compared; faulty links
// (drops, delays, duplicates, reordering, silence, motors off) must end in a stop with a
// reason, never in a command past a limit; a controller that is not ready is refused.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "egm_session.hpp"
#include "optrack/egm/egm_robot_link.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace {

using optrack::sim::TrackingRunOptions;
using optrack::sim::TrackingRunResult;
using optrack::sim::TrackingRunStatus;
namespace egm = optrack::egm;
using optrack::egm_test::EgmRun;
using optrack::egm_test::link_options;
using optrack::egm_test::plan;
using optrack::egm_test::Plan;
using optrack::egm_test::run_in_process;
using optrack::egm_test::run_over_egm;

void report(const char* what, const EgmRun& r) {
  const auto& t = r.result.tracking;
  std::printf("[%s] %s: traverse %.4f s, max dev %.4f mm, violations %ld | link: accepted %ld dup %ld stale %ld "
              "lost %ld missed %ld clipped %ld | peer: sent %ld dropped %ld applied %ld max |u|/limit %.3f\n  %s\n",
              what, optrack::sim::to_string(r.result.status), t.traverse_time_s, 1e3 * t.max_deviation_m,
              t.torque_violations, r.counters.accepted, r.counters.duplicates, r.counters.stale, r.counters.lost,
              r.missed, r.clipped, r.peer.feedback_sent, r.peer.feedback_dropped, r.peer.commands_applied,
              r.peer.max_speed_ratio, r.result.message.c_str());
}

// Nothing past a limit reached the robot: every speed reference the controller received was
// within the joints' velocity limits and the plan's bound, none had to be clipped.
void expect_within_limits(const EgmRun& r) {
  EXPECT_LE(r.peer.max_speed_ratio, 1.0);
  EXPECT_LE(r.peer.max_speed_rad_s.maxCoeff(), 0.3 + 1e-9) << "the plan's |u| <= 0.3 rad/s";
  EXPECT_EQ(r.clipped, 0);
  EXPECT_EQ(r.result.tracking.torque_violations, 0);
}

// Stopped safely: the session says why, and the stop reached the wire: the controller holds
// a zero speed reference (its servo brakes the joints; the robot is not left moving).
void expect_stopped_safely(const EgmRun& r, const std::string& reason) {
  EXPECT_EQ(r.result.status, TrackingRunStatus::kStopped) << r.result.message;
  EXPECT_NE(r.result.robot_fault.find(reason), std::string::npos) << r.result.robot_fault;
  EXPECT_NE(r.result.message.find("robot fault"), std::string::npos);
  ASSERT_EQ(r.peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(r.peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0) << "the controller was left with a moving reference";
  expect_within_limits(r);
}

TEST(EgmTracking, ThroughTheProtocolTheFiguresAreTheInProcessOnes) {
  ASSERT_EQ(plan().solution.status, optrack::engine::SolveStatus::kOptimal);
  const TrackingRunResult local = run_in_process();
  ASSERT_EQ(local.status, TrackingRunStatus::kReachedEnd) << local.message;
  const EgmRun r = run_over_egm(link_options());
  report("egm lockstep", r);
  std::printf("[in-process] traverse %.4f s, max dev %.4f mm\n", local.tracking.traverse_time_s,
              1e3 * local.tracking.max_deviation_m);
  ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
  const auto& e = r.result.tracking;
  const auto& l = local.tracking;
  for (const auto* t : {&l, &e}) {
    std::printf("[%s] tip max %.4f rms %.4f; tracking max %.4f rms %.4f; spline max %.4f rms %.4f; flange max %.4f rms %.4f mm\n",
                t == &l ? "in-process" : "egm", 1e3 * t->max_deviation_m, 1e3 * t->rms_deviation_m,
                1e3 * t->tracking_deviation_max_m, 1e3 * t->tracking_deviation_rms_m, 1e3 * t->spline_deviation_max_m,
                1e3 * t->spline_deviation_rms_m, 1e3 * t->flange_deviation_max_m, 1e3 * t->flange_deviation_rms_m);
  }
  // Stated tolerances (docs/egm.md §7): the same positions reach the PVC (degrees on the wire
  // lose nothing a double keeps) in the same order (lockstep), but EGM sends no joint speeds:
  // the link estimates them from the last three positions; and the deviation is sampled once
  // per 4 ms period instead of every 1 ms. Measured: traverse 2.0208 s against 2.0205 s; at
  // the flange max deviation 0.044 mm against 0.051 mm (rms 0.0082 / 0.0095), at the probe
  // tip, 3 times the flange's on this path (the wrist's errors turn the probe), 0.133 against
  // 0.155 mm (rms 0.025 / 0.029): the 4 ms sampling misses 14 % of either's peak. The flange
  // is held to the 0.02 mm it always was; the tip, in proportion, to 20 % of the in-process
  // figure.
  EXPECT_NEAR(e.traverse_time_s, l.traverse_time_s, 0.002 * l.traverse_time_s);
  EXPECT_NEAR(e.flange_deviation_max_m, l.flange_deviation_max_m, 0.02e-3);
  EXPECT_NEAR(e.flange_deviation_rms_m, l.flange_deviation_rms_m, 0.02e-3);
  EXPECT_NEAR(e.max_deviation_m, l.max_deviation_m, 0.2 * l.max_deviation_m);
  EXPECT_NEAR(e.rms_deviation_m, l.rms_deviation_m, 0.2 * l.rms_deviation_m);
  EXPECT_LE(e.max_deviation_m, 1e-3);
  EXPECT_EQ(e.torque_violations, l.torque_violations);
  EXPECT_EQ(r.missed, 0) << "lockstep on loopback with 0.5 s of slack";
  EXPECT_EQ(r.counters.duplicates + r.counters.stale + r.counters.malformed, 0);
  expect_within_limits(r);
  EXPECT_TRUE(r.result.robot_fault.empty());
  // The session left the controller holding zero speed at the end of the path (with the last
  // period's correction held instead, the robot crept 9 mrad in the peer's second after it).
  ASSERT_EQ(r.peer.held_u_rad_s.size(), 6);
  EXPECT_EQ(r.peer.held_u_rad_s.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_LE((r.peer.q - plan().request.problem.path.evaluate(1.0).q).cwiseAbs().maxCoeff(), 2e-3);
}

// Lockstep with faults: the link's slack (0.2 s) is far above the machine's stalls (two cores,
// four builds: 50 ms measured), so that every missed period is a datagram the peer did not send
// in time, and the peer steps only on an answer (a resend of the held reference after a miss
// is one); max_missed_periods stays at its default 3. With 20 ms of slack, stalls made runs of
// 9 misses, and with 50 held the robot ran on its held reference 10 mm off the path: what the
// default bound is there to prevent.
egm::EgmRobotLinkOptions faulty_link_options() {
  auto lo = link_options();
  lo.feedback_slack_s = 0.2;
  return lo;
}

TEST(EgmTracking, DroppedFeedbackIsHeldThroughAndCounted) {
  const EgmRun r = run_over_egm(faulty_link_options(), [](egm::EgmPeerOptions& po) {
    po.faults.drop_fraction = 0.03;
    po.faults.seed = 7;
    po.lockstep_timeout_s = 2.0;
  });
  report("drops 3 %", r);
  ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
  EXPECT_GT(r.peer.feedback_dropped, 0);
  // Each drop in the session is one missed period (drops before it, while the link checks the
  // controller, and after it are no misses), and a gap in the sequence numbers.
  EXPECT_GE(r.missed, r.peer.feedback_dropped - 2);
  EXPECT_LE(r.missed, r.peer.feedback_dropped);
  EXPECT_GE(r.counters.lost, r.missed);
  EXPECT_LE(r.counters.lost, r.peer.feedback_dropped);
  expect_within_limits(r);
  EXPECT_LE(r.result.tracking.max_deviation_m, 1e-3);
}

TEST(EgmTracking, DuplicatedAndReorderedFeedbackIsSkipped) {
  const EgmRun r = run_over_egm(faulty_link_options(), [](egm::EgmPeerOptions& po) {
    po.faults.duplicate_fraction = 0.3;
    po.faults.reorder_fraction = 0.03;
    po.faults.seed = 11;
    po.lockstep_timeout_s = 2.0;
  });
  report("duplicates 30 %, reordering 3 %", r);
  ASSERT_EQ(r.result.status, TrackingRunStatus::kReachedEnd) << r.result.message;
  EXPECT_GT(r.peer.duplicated, 0);
  EXPECT_GT(r.peer.reordered, 0);
  EXPECT_GT(r.counters.duplicates, 0);
  EXPECT_EQ(r.counters.stale, r.peer.reordered) << "each held-back datagram arrives after its successor";
  expect_within_limits(r);
  EXPECT_LE(r.result.tracking.max_deviation_m, 1e-3);
}

TEST(EgmTracking, LateFeedbackStopsTheSessionAfterTheMissesAllowed) {
  auto lo = link_options();
  lo.feedback_slack_s = 0.005;
  lo.max_missed_periods = 2;
  const EgmRun r = run_over_egm(lo, [](egm::EgmPeerOptions& po) {
    po.faults.delay_fraction = 1.0;   // every feedback from the start ...
    po.faults.delay_s = 0.05;         // ... 50 ms late: 12 periods
    // The controller waits for each answer (a shorter wait stepped its clock on its own: 8 ms
    // a message, which the cycle check refuses before motion, docs/egm.md §4).
    po.lockstep_timeout_s = 0.2;
  });
  report("all feedback 50 ms late", r);
  expect_stopped_safely(r, "no feedback from the controller for 3 periods in a row (at most 2 are held");
}

// A delay that is the same for every message is no missed period (they still come every 4 ms)
// and nothing in EGM dates a measurement: the PVC closes its loop on stale joints and the tool
// swings off the path (outside check: 18-21 mm at 20-50 ms). The path supervision stops it.
TEST(EgmTracking, AConstantFeedbackDelayIsStoppedByThePathSupervision) {
  auto lo = link_options();
  lo.feedback_slack_s = 0.2;  // no missed period: only the supervision may stop it
  lo.max_missed_periods = 50;
  TrackingRunOptions o;
  o.max_deviation_m = 0.002;
  const EgmRun r = run_over_egm(lo, [](egm::EgmPeerOptions& po) {
    po.lockstep = false;            // the controller's own 4 ms clock
    po.faults.delay_fraction = 1.0; // every feedback ...
    po.faults.delay_s = 0.03;       // ... 30 ms old when it arrives
  }, o);
  report("every feedback 30 ms late, real time", r);
  expect_stopped_safely(r, "the tool left the path");
  EXPECT_FALSE(r.result.tracking.reached_end);
}

// One reference per controller cycle (docs/egm.md §4): an 8 ms session against a 4 ms
// controller ran its clock off by two and "tracked" faster than the time-optimal plan.
TEST(EgmTracking, ASessionPeriodThatIsNotTheControllersCycleIsRefused) {
  auto lo = link_options();
  lo.period_s = 0.008;
  TrackingRunOptions o;
  o.period_s = 0.008;
  const EgmRun r = run_over_egm(lo, {}, o);
  EXPECT_EQ(r.result.status, TrackingRunStatus::kError) << r.result.message;
  EXPECT_NE(r.result.message.find("the period must be the controller's EGM cycle"), std::string::npos)
      << r.result.message;
  EXPECT_EQ(r.peer.max_speed_rad_s.maxCoeff(), 0.0) << "a refused session moved the robot";
}

TEST(EgmTracking, AControllerThatFallsSilentMidPathIsStopped) {
  auto lo = link_options();
  lo.feedback_slack_s = 0.01;
  lo.max_missed_periods = 3;
  const EgmRun r = run_over_egm(lo, [](egm::EgmPeerOptions& po) {
    po.faults.silent_after_s = 0.3;
    po.lockstep_timeout_s = 0.05;
  });
  report("silent after 0.3 s", r);
  expect_stopped_safely(r, "no feedback");
  EXPECT_FALSE(r.result.tracking.reached_end);
  // The stop went out on the wire: the controller's last commands were zero speed.
  EXPECT_GT(r.peer.commands_applied, 0);
}

TEST(EgmTracking, MotorsGoingOffMidPathStopTheSession) {
  const EgmRun r = run_over_egm(link_options(), [](egm::EgmPeerOptions& po) { po.faults.motors_off_after_s = 0.3; });
  report("motors off at 0.3 s", r);
  expect_stopped_safely(r, "motors are off");
}

TEST(EgmTracking, EstopReachesTheWireInTheNextPeriod) {
  TrackingRunOptions o;
  int periods = 0;
  o.estop = [&periods] { return ++periods > 40; };  // e-stop at the 41st period
  const EgmRun r = run_over_egm(link_options(), {}, o);
  report("e-stop", r);
  EXPECT_EQ(r.result.status, TrackingRunStatus::kEstopped);
  EXPECT_TRUE(r.result.estop.triggered);
  // The first datagram sent after the poll that saw the e-stop carried u = 0: the step of
  // the same period (the link sends at the start of its step).
  EXPECT_LE(r.result.estop.effect_time_s - r.result.estop.poll_time_s, 1e-9);
  ASSERT_EQ(r.peer.qd.size(), 6);
  EXPECT_LT(r.peer.qd.cwiseAbs().maxCoeff(), 0.02);
  // Every period after the e-stop sent u = 0: the robot came to rest within its servo's lag.
  EXPECT_LE(r.result.estop.time_to_rest_s, 0.1);
  expect_within_limits(r);
}

// --- refusals before motion ---

TrackingRunResult refused_with(const std::function<void(egm::EgmPeerOptions&)>& setup) {
  auto lo = link_options();
  lo.connect_timeout_s = 5.0;
  const EgmRun r = run_over_egm(lo, setup);
  EXPECT_EQ(r.result.status, TrackingRunStatus::kError) << r.result.message;
  // Nothing moved: no speed reference other than zero reached the controller.
  EXPECT_EQ(r.peer.max_speed_rad_s.maxCoeff(), 0.0);
  return r.result;
}

TEST(EgmTracking, MotorsOffIsRefused) {
  const auto r = refused_with([](egm::EgmPeerOptions& po) { po.motors = egm::MotorState::kOff; });
  EXPECT_NE(r.message.find("motors are off"), std::string::npos) << r.message;
}

TEST(EgmTracking, RapidStoppedIsRefused) {
  const auto r = refused_with([](egm::EgmPeerOptions& po) { po.rapid = egm::RapidState::kStopped; });
  EXPECT_NE(r.message.find("RAPID execution is stopped"), std::string::npos) << r.message;
}

TEST(EgmTracking, EgmNotRunningIsRefused) {
  const auto r = refused_with([](egm::EgmPeerOptions& po) { po.egm = egm::EgmState::kStopped; });
  EXPECT_NE(r.message.find("EGM state is stopped"), std::string::npos) << r.message;
}

TEST(EgmTracking, ARobotAwayFromThePlansStartIsRefused) {
  const auto r = refused_with([](egm::EgmPeerOptions& po) { po.q0[2] += 0.1; });
  EXPECT_NE(r.message.find("not at the plan's start: joint 3"), std::string::npos) << r.message;
}

TEST(EgmTracking, NoControllerIsRefusedAfterTheTimeout) {
  const Plan& p = plan();
  auto lo = link_options();
  lo.connect_timeout_s = 0.2;
  egm::EgmRobotLink link(lo, 6);
  TrackingRunOptions o;
  o.robot = egm::session_robot(link);
  const auto r = optrack::sim::run_tracking_session(p.robot, p.robot, p.request.problem, p.solution, o);
  EXPECT_EQ(r.status, TrackingRunStatus::kError);
  EXPECT_NE(r.message.find("no EGM message from the controller"), std::string::npos) << r.message;
}

TEST(EgmTracking, SimulatedMismatchOptionsAreRefusedForARealRobot) {
  const Plan& p = plan();
  egm::EgmRobotLink link(link_options(), 6);
  TrackingRunOptions o;
  o.robot = egm::session_robot(link);
  o.payload.mass_kg = 1.0;
  const auto r = optrack::sim::run_tracking_session(p.robot, p.robot, p.request.problem, p.solution, o);
  EXPECT_EQ(r.status, TrackingRunStatus::kError);
  EXPECT_NE(r.message.find("simulated robot"), std::string::npos) << r.message;
}

}  // namespace
