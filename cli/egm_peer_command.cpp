#include "egm_peer_command.hpp"

#include <atomic>
#include <csignal>
#include <iostream>
#include <map>
#include <string>

#include "egm_peer.hpp"
#include "optrack/api/identification_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/sim/identification_run.hpp"
#include "track_command.hpp"

namespace optrack::cli {

namespace {

std::atomic<bool> g_stop{false};  // lock-free: set from the signal handler
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void on_signal(int) { g_stop.store(true); }

}  // namespace

const CliCommand& egm_peer_spec() {
  static const CliCommand cmd = [] {
    const egm::EgmPeerOptions d;
    return CliCommand{
        "egm-peer",
        "--port PORT [options]",
        "the simulated IRB140 as an ABB controller speaking EGM over UDP (for track --egm)",
        "Plays the robot controller of Externally Guided Motion (docs/egm.md §6): every 4 ms it\n"
        "sends an EgmRobot datagram (joints in degrees, motors / RAPID / EGM state) to\n"
        "HOST:PORT, where `optrack track --egm HOST:PORT` listens, and follows the speed\n"
        "references of the EgmSensor answers with the simulated robot's own velocity servo.\n"
        "Runs until SIGINT or SIGTERM (or --run-for-s), then prints its figures as JSON.",
        {{"port", "PORT", "the sensor's UDP port (optrack track --egm's) (required)", ""},
         {"host", "HOST", "the sensor's address", d.sensor.host},
         {"plan", "RESULT.json", "start at rest at this plan's first point (else at q = 0)", ""},
         {"bar", "FILE|preset:NAME",
          "play the identification cell instead (docs/egm.md §10): the robot with the JR3 and\n"
          "probe at the approach start of this bar (optrack identify's --bar), following the\n"
          "planned joints with the speed references fed forward, the JR3's wrench in every\n"
          "EgmRobot's measuredForce (for optrack identify --egm)",
          ""},
         {"sensor-seed", "K", "with --bar: the JR3's noise seed (optrack identify's --seed)", "1"},
         {"lockstep", "", "step only after each answer (or --lockstep-timeout-s): the in-process order", ""},
         {"lockstep-timeout-s", "S", "lockstep: step anyway after this long without an answer [s]",
          default_text(d.lockstep_timeout_s)},
         {"comm-timeout-s", "S", "stop the EGM motion after this long without an answer [s]",
          default_text(d.comm_timeout_s)},
         {"run-for-s", "S", "stop after this much controller time [s]", ""},
         {"motors", "on|off", "the motor state reported", "on"},
         {"rapid", "running|stopped", "the RAPID execution state reported", "running"},
         {"egm-state", "running|stopped", "the EGM state reported", "running"},
         {"drop", "F", "test faults: share of feedback datagrams dropped, in [0, 1]", "0"},
         {"duplicate", "F", "test faults: share sent twice, in [0, 1]", "0"},
         {"reorder", "F", "test faults: share held back and sent after the next one, in [0, 1]", "0"},
         {"delay-fraction", "F", "test faults: share sent --delay-s late, in [0, 1]", "0"},
         {"delay-s", "S", "test faults: the delay [s], in [0, 10]", "0"},
         {"silent-after-s", "S", "test faults: send nothing from this controller time on [s]", ""},
         {"seed", "N", "seed of the fault draws", "1"}},
        "Exit status: 0 after a stop, 1 the UDP socket could not be opened or bound, 2 bad input."};
  }();
  return cmd;
}

int run_egm_peer(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  if (const int rc = read_command_flags(argc, argv, egm_peer_spec(), flags); rc >= 0) return rc;
  if (!flags.count("port")) return fail("--port is required (optrack egm-peer --help)");
  egm::EgmPeerOptions o;
  double port = 0.0;
  if (!number_flag(flags, "port", port) || !(port >= 1 && port <= 65535) || port != static_cast<int>(port)) {
    return fail("--port: must be a whole number in [1, 65535]");
  }
  o.sensor.port = static_cast<int>(port);
  if (flags.count("host")) o.sensor.host = flags["host"];
  o.robot = api::builtin_robot("irb140");
  if (flags.count("plan")) {
    TrackedPlan plan;
    if (const int rc = load_plan(flags["plan"], plan); rc >= 0) return rc;
    o.q0 = plan.parsed.problem.path.evaluate(0.0).q;
    const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(plan.parsed.problem.model.get());
    if (rb != nullptr) {
      o.robot = rb->description();
      o.tool_mass_kg = rb->payload().mass_kg;
    }
  }
  if (flags.count("bar")) {
    if (flags.count("plan")) return fail("--bar and --plan: give one (the cell starts at the bar's approach)");
    std::string bar_error;
    const auto bar_json = read_bar_argument(flags["bar"], bar_error);
    if (!bar_json) return fail(bar_error);
    sim::IdentificationRunOptions io;
    try {
      io.bar = api::parse_bar_json(*bar_json, "");
    } catch (const api::ValidationError& e) {
      print_validation("egm-peer", flags["bar"] + " is not a valid bar", e);
      return 2;
    }
    std::map<std::string, std::string> seed{{"seed", flags.count("sensor-seed") ? flags["sensor-seed"] : "1"}};
    if (!seed_flag(seed, io.seed)) return fail("--sensor-seed: must be an integer in [0, 2000000000]");
    const auto cell = sim::identification_cell(o.robot, io);
    if (!cell.start_q) return fail("--bar: no joint configuration reaches the approach start");
    o.cell = cell.scene;
  }
  o.lockstep = flags.count("lockstep") > 0;
  double seed = 1.0;
  for (const auto& [key, out] : std::initializer_list<std::pair<const char*, double*>>{
           {"lockstep-timeout-s", &o.lockstep_timeout_s}, {"comm-timeout-s", &o.comm_timeout_s},
           {"run-for-s", &o.run_for_s}, {"drop", &o.faults.drop_fraction}, {"duplicate", &o.faults.duplicate_fraction},
           {"reorder", &o.faults.reorder_fraction}, {"delay-fraction", &o.faults.delay_fraction},
           {"delay-s", &o.faults.delay_s}, {"silent-after-s", &o.faults.silent_after_s}, {"seed", &seed}}) {
    if (!number_flag(flags, key, *out)) return fail(std::string("--") + key + ": '" + flags[key] + "' is not a number");
  }
  if (!(seed >= 0.0 && seed <= 9007199254740992.0) || seed != static_cast<double>(static_cast<std::uint64_t>(seed))) {
    return fail("--seed: must be a whole number >= 0");
  }
  o.faults.seed = static_cast<std::uint64_t>(seed);
  if (flags.count("motors")) {
    const std::string& v = flags["motors"];
    if (v != "on" && v != "off") return fail("--motors: must be on or off");
    o.motors = v == "on" ? egm::MotorState::kOn : egm::MotorState::kOff;
  }
  if (flags.count("rapid")) {
    const std::string& v = flags["rapid"];
    if (v != "running" && v != "stopped") return fail("--rapid: must be running or stopped");
    o.rapid = v == "running" ? egm::RapidState::kRunning : egm::RapidState::kStopped;
  }
  if (flags.count("egm-state")) {
    const std::string& v = flags["egm-state"];
    if (v != "running" && v != "stopped") return fail("--egm-state: must be running or stopped");
    o.egm = v == "running" ? egm::EgmState::kRunning : egm::EgmState::kStopped;
  }
  std::unique_ptr<egm::EgmPeer> peer;
  try {
    peer = std::make_unique<egm::EgmPeer>(o);
  } catch (const std::invalid_argument& e) {
    return fail(std::string("egm-peer: ") + e.what());
  } catch (const std::runtime_error& e) {
    return fail(std::string("egm-peer: ") + e.what(), 1);
  }
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::cerr << "optrack egm-peer: controller on UDP port " << peer->local_port() << ", sending to "
            << o.sensor.to_string() << (o.lockstep ? " (lockstep)" : " (real time, 4 ms)") << std::endl;
  const egm::EgmPeerStats s = peer->run(g_stop);
  nlohmann::json j = {{"cycles", s.cycles},
                      {"time_s", s.time_s},
                      {"feedback_sent", s.feedback_sent},
                      {"feedback_dropped", s.feedback_dropped},
                      {"duplicated", s.duplicated},
                      {"reordered", s.reordered},
                      {"delayed", s.delayed},
                      {"commands_received", s.commands_received},
                      {"commands_applied", s.commands_applied},
                      {"commands_malformed", s.commands_malformed},
                      {"commands_stale", s.commands_stale},
                      {"max_speed_ratio", s.max_speed_ratio},
                      {"comm_timed_out", s.comm_timed_out},
                      {"final_q_rad", std::vector<double>(s.q.data(), s.q.data() + s.q.size())},
                      {"final_qd_rad_s", std::vector<double>(s.qd.data(), s.qd.data() + s.qd.size())}};
  std::cout << j.dump() << std::endl;
  return 0;
}

}  // namespace optrack::cli
