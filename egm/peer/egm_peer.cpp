#include "egm_peer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

#include "optrack/egm/egm_link.hpp"
#include "optrack/sim/bullet_plant.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::egm {

bool PeerFaults::any() const {
  return drop_fraction > 0.0 || duplicate_fraction > 0.0 || reorder_fraction > 0.0 || delay_fraction > 0.0 ||
         std::isfinite(silent_after_s) || std::isfinite(motors_off_after_s);
}

void EgmPeerOptions::validate() const {
  if (sensor.port <= 0 || sensor.port > 65535) throw std::invalid_argument("sensor.port: must be in [1, 65535]");
  if (local_port < 0 || local_port > 65535) throw std::invalid_argument("local_port: must be in [0, 65535]");
  robot.validate();
  if (q0.size() != 0 && q0.size() != robot.dof()) throw std::invalid_argument("q0: must have one entry per joint");
  if (!(tool_mass_kg >= 0.0 && tool_mass_kg <= 100.0)) throw std::invalid_argument("tool_mass_kg: must be in [0, 100]");
  const double steps = period_s / 0.001;
  if (!(period_s > 0.0) || std::abs(steps - std::round(steps)) > 1e-9 || std::round(steps) < 1) {
    throw std::invalid_argument("period_s: must be a whole number of 1 ms physics steps");
  }
  if (!(lockstep_timeout_s > 0.0)) throw std::invalid_argument("lockstep_timeout_s: must be > 0");
  if (!(comm_timeout_s > 0.0)) throw std::invalid_argument("comm_timeout_s: must be > 0");
  for (double f : {faults.drop_fraction, faults.duplicate_fraction, faults.reorder_fraction, faults.delay_fraction}) {
    if (!(f >= 0.0 && f <= 1.0)) throw std::invalid_argument("faults: fractions must be in [0, 1]");
  }
  if (!(faults.delay_s >= 0.0 && faults.delay_s <= 10.0)) throw std::invalid_argument("faults.delay_s: must be in [0, 10] s");
  if (!(run_for_s > 0.0)) throw std::invalid_argument("run_for_s: must be > 0");
  // Unset = infinity (never); a time before the start is a mistake, not "at once".
  if (!(faults.silent_after_s >= 0.0)) throw std::invalid_argument("faults.silent_after_s: must be >= 0 s");
  if (!(faults.motors_off_after_s >= 0.0)) throw std::invalid_argument("faults.motors_off_after_s: must be >= 0 s");
}

namespace {

using Clock = std::chrono::steady_clock;

sim::SceneOptions scene_options(const EgmPeerOptions& o) {
  sim::SceneOptions so;
  so.robot = o.robot;
  so.initial_q = o.q0;
  if (o.tool_mass_kg > 0.0) {
    sim::ToolOptions tool;
    tool.mass.mass_kg = o.tool_mass_kg;
    so.tool = tool;
  }
  so.control_period_steps = static_cast<int>(std::lround(o.period_s / so.step_s));
  return so;
}

}  // namespace

struct EgmPeer::Impl {
  EgmPeerOptions o;
  std::unique_ptr<sim::BulletPlant> plant;  // the bare robot, velocity references
  std::unique_ptr<sim::Scene> cell;         // or the identification cell, position references
  UdpSocket socket;
  std::mt19937_64 rng;
  std::uniform_real_distribution<double> uni{0.0, 1.0};
  struct Pending {
    Clock::time_point release;
    std::string bytes;
  };
  std::deque<Pending> outbox;          // delayed datagrams, by release time
  std::optional<std::string> held;     // a datagram held back to be sent after the next
  Eigen::VectorXd u, vlim, planned;   // the held speed reference [rad/s] and, in a cell, position [rad]
  std::optional<Eigen::VectorXd> hold_q;  // where a cell's robot holds when it must not move
  std::optional<std::uint32_t> last_cmd_seq;
  double last_cmd_time_s = 0.0;        // controller time of the last applied command
  std::uint32_t seq = 0;
  EgmPeerStats stats;

  explicit Impl(EgmPeerOptions opts)
      : o((opts.validate(), std::move(opts))),
        socket(Endpoint{"0.0.0.0", o.local_port}),
        rng(o.faults.seed) {
    if (o.cell) {
      cell = std::make_unique<sim::Scene>(*o.cell);
    } else {
      plant = std::make_unique<sim::BulletPlant>(scene_options(o), engine::ControlSignal::kVelocityReference);
    }
    socket.set_peer(o.sensor);
    const int n = dof();
    u.setZero(n);
    planned = q();
    vlim.resize(n);
    for (int i = 0; i < n; ++i) vlim[i] = o.robot.joints[static_cast<std::size_t>(i)].limits.velocity;
    stats.max_speed_rad_s.setZero(n);
  }

  int dof() const { return cell ? cell->dof() : plant->dof(); }
  Eigen::VectorXd q() const { return cell ? cell->q() : plant->q(); }
  Eigen::VectorXd qd() const { return cell ? cell->qd() : plant->qd(); }
  double now_s() const { return cell ? cell->time_s() : plant->time_s(); }

  MotorState motors() const { return now_s() >= o.faults.motors_off_after_s ? MotorState::kOff : o.motors; }
  EgmState egm_state() const { return stats.comm_timed_out ? EgmState::kStopped : o.egm; }

  // Sends what is due from the delay queue.
  void flush(Clock::time_point now) {
    while (!outbox.empty() && outbox.front().release <= now) {
      socket.send(outbox.front().bytes);
      outbox.pop_front();
    }
  }

  void emit(std::string bytes) {
    const PeerFaults& f = o.faults;
    if (now_s() >= f.silent_after_s) {
      ++stats.feedback_dropped;
      return;
    }
    if (f.drop_fraction > 0.0 && uni(rng) < f.drop_fraction) {
      ++stats.feedback_dropped;
      return;
    }
    const auto send_now = [&](const std::string& b) {
      if (f.delay_fraction > 0.0 && uni(rng) < f.delay_fraction) {
        ++stats.delayed;
        outbox.push_back({Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(f.delay_s)), b});
        return;
      }
      socket.send(b);
    };
    if (held) {
      send_now(bytes);  // the newer one first, then the one held back
      send_now(*held);
      held.reset();
    } else if (f.reorder_fraction > 0.0 && uni(rng) < f.reorder_fraction) {
      ++stats.reordered;
      held = std::move(bytes);
      return;
    } else {
      send_now(bytes);
    }
    ++stats.feedback_sent;
    if (f.duplicate_fraction > 0.0 && uni(rng) < f.duplicate_fraction) {
      ++stats.duplicated;
      socket.send(bytes);
    }
  }

  void send_feedback() {
    RobotMessage m;
    m.seqno = ++seq;
    const double t = now_s();
    m.tm_ms = static_cast<std::uint32_t>(std::lround(t * 1e3));
    m.feedback_time_us = static_cast<std::uint64_t>(std::llround(t * 1e6));
    const Eigen::VectorXd q = this->q();
    if (cell) {
      const engine::Wrench& w = cell->sensor_sample().wrench;
      m.measured_force = {w.force_N.x(), w.force_N.y(), w.force_N.z(), w.torque_N_m.x(), w.torque_N_m.y(), w.torque_N_m.z()};
    }
    m.feedback_deg.resize(static_cast<std::size_t>(q.size()));
    m.planned_deg.resize(static_cast<std::size_t>(q.size()));
    for (Eigen::Index i = 0; i < q.size(); ++i) {
      m.feedback_deg[static_cast<std::size_t>(i)] = q[i] * kDegPerRad;
      m.planned_deg[static_cast<std::size_t>(i)] = q[i] * kDegPerRad;
    }
    m.motors = motors();
    m.rapid = o.rapid;
    m.egm = egm_state();
    m.convergence_met = true;
    emit(encode(m));
  }

  // Takes one datagram: true if it was a fresh command (applied as the held u).
  bool take(const std::string& bytes) {
    ++stats.commands_received;
    const std::optional<SensorMessage> m = decode_sensor(bytes);
    if (!m || static_cast<int>(m->speed_deg_s.size()) != dof() ||
        (cell && static_cast<int>(m->planned_deg.size()) != dof())) {
      ++stats.commands_malformed;
      return false;
    }
    if (last_cmd_seq && !seq_after(m->seqno, *last_cmd_seq)) {
      ++stats.commands_stale;
      return false;
    }
    last_cmd_seq = m->seqno;
    last_cmd_time_s = now_s();
    ++stats.commands_applied;
    const Eigen::VectorXd q_now = q();
    for (int i = 0; i < dof(); ++i) {
      const double v = m->speed_deg_s[static_cast<std::size_t>(i)] / kDegPerRad;
      u[i] = std::isfinite(v) ? v : 0.0;
      if (cell) {
        const double p = m->planned_deg[static_cast<std::size_t>(i)] / kDegPerRad;
        planned[i] = std::isfinite(p) ? p : q_now[i];
      }
      stats.max_speed_rad_s[i] = std::max(stats.max_speed_rad_s[i], std::abs(u[i]));
      stats.max_speed_ratio = std::max(stats.max_speed_ratio, std::abs(u[i]) / vlim[i]);
    }
    return true;
  }

  // Reads until `deadline` (or a stop request, looked at every 20 ms); with `until_command`,
  // returns at the first fresh command.
  void drain(Clock::time_point deadline, bool until_command, const std::atomic<bool>& stop) {
    for (;;) {
      if (stop.load(std::memory_order_relaxed)) return;
      Clock::time_point next_release = std::min(deadline, Clock::now() + std::chrono::milliseconds(20));
      if (!outbox.empty()) next_release = std::min(next_release, outbox.front().release);
      const std::optional<std::string> b = socket.receive(next_release);
      flush(Clock::now());
      if (b) {
        if (take(*b) && until_command) return;
        continue;
      }
      if (Clock::now() >= deadline) return;
    }
  }

  void step_cycle() {
    // The controller's own supervision: once a sensor has answered, no command for
    // comm_timeout_s stops the EGM motion (for good: RAPID has to start it again).
    if (last_cmd_seq && now_s() - last_cmd_time_s > o.comm_timeout_s) stats.comm_timed_out = true;
    const bool hold = stats.comm_timed_out || motors() != MotorState::kOn || o.egm != EgmState::kRunning ||
                      o.rapid != RapidState::kRunning;
    const int steps = static_cast<int>(std::lround(o.period_s / 0.001));
    if (cell) {
      // Position guidance: the servo follows the planned joints with the speed reference fed
      // forward; held (the EGM motion stopped, motors off) it stays where it was then.
      if (hold && !hold_q) hold_q = q();
      if (!hold) hold_q.reset();
      if (hold) {
        cell->set_references({*hold_q, Eigen::VectorXd::Zero(dof()), {}});
      } else {
        cell->set_references({planned, u, {}});
      }
      for (int k = 0; k < steps; ++k) cell->step();
    } else {
      plant->command(hold ? Eigen::VectorXd::Zero(dof()) : u);
      for (int k = 0; k < steps; ++k) plant->step();
    }
    ++stats.cycles;
  }
};

namespace {
EgmPeerOptions with_cell_robot(EgmPeerOptions o) {
  if (o.cell) {  // the cell's robot, where the cell starts
    o.robot = o.cell->robot;
    o.q0 = o.cell->initial_q;
  }
  return o;
}
}  // namespace

EgmPeer::EgmPeer(EgmPeerOptions options) : impl_(std::make_unique<Impl>(with_cell_robot(std::move(options)))) {}
EgmPeer::~EgmPeer() = default;

int EgmPeer::local_port() const { return impl_->socket.local_port(); }

EgmPeerStats EgmPeer::run(const std::atomic<bool>& stop) {
  Impl& p = *impl_;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(p.o.period_s));
  const auto lockstep_wait =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(p.o.lockstep_timeout_s));
  Clock::time_point tick = Clock::now();
  while (!stop.load(std::memory_order_relaxed) && p.now_s() < p.o.run_for_s) {
    p.send_feedback();
    if (p.o.lockstep) {
      p.drain(Clock::now() + lockstep_wait, /*until_command=*/true, stop);
    } else {
      tick += period;
      p.drain(tick, /*until_command=*/false, stop);
    }
    p.step_cycle();
  }
  // What arrived before the stop is still taken (a sensor's last "stay" is the held u).
  const std::atomic<bool> go_on{false};
  p.drain(Clock::now(), /*until_command=*/false, go_on);
  p.stats.time_s = p.now_s();
  p.stats.q = p.q();
  p.stats.qd = p.qd();
  p.stats.held_u_rad_s = p.u;
  return p.stats;
}

}  // namespace optrack::egm
