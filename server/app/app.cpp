#include "app.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <pthread.h>
#include <thread>
#include <unistd.h>

#include "database.hpp"
#include "http_server.hpp"
#include "job_queue.hpp"
#include "log.hpp"
#include "robot_node.hpp"
#include "robot_service.hpp"
#include "runners.hpp"

namespace optrack::server::app {

namespace {

bool is_loopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

}  // namespace

void configure_log(const Config& config) {
  // load_config() has validated both names.
  log::configure({log::parse_level(config.log_level).value_or(log::Level::kInfo),
                  log::parse_format(config.log_format).value_or(log::Format::kText), 2,
                  {config.api_token}});
}

int run_server(const Config& config, const std::string& executable_dir) {
  if (log::enabled(log::Level::kDebug)) {
    log::Line line(log::Level::kDebug, "config");
    for (const auto& key : config_keys()) {
      const std::string value = config_value(config, key);
      line.field(key, config_secret(key) ? (value.empty() ? "" : "[set]") : value);
    }
  }
  if (!is_loopback(config.host) && config.api_token.empty() && !config.allow_remote_without_token) {
    log::Line(log::Level::kError, "server")
        .field("msg", "refusing to listen without an API token; set --api-token-file, or "
                      "--allow-remote-without-token true")
        .field("host", config.host);
    return 2;
  }
  if (!is_loopback(config.host) && !config.api_token.empty() &&
      config.api_token.size() < kMinRemoteTokenLength) {
    log::Line(log::Level::kError, "server")
        .field("msg", "refusing to listen beyond loopback with an API token shorter than 16 "
                      "characters")
        .field("host", config.host);
    return 2;
  }
  // Block the termination signals in every thread; one thread waits for them (sigwait), so
  // that PID 1 in a container also stops cleanly: as PID 1, a process that installs no
  // handler ignores SIGTERM.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  // The robot: the embedded simulated one, or a controller over EGM whose port must be ours
  // to bind (docs/egm.md §9); a misconfigured robot stops the start, not the first session.
  const jobs::RobotTarget robot_target{config.robot_egm_host, config.robot_egm_port, config.robot_egm_max_missed,
                                       config.robot_egm_slack_s, config.robot_egm_connect_timeout_s};
  if (const auto why = robot_target.problem()) {
    log::Line(log::Level::kError, "server").field("msg", "cannot drive the configured robot: " + *why);
    return 2;
  }
  if (!storage::is_postgres_url(config.db)) {
    const std::filesystem::path db_path(config.db);
    if (db_path.has_parent_path()) std::filesystem::create_directories(db_path.parent_path());
  }
  // Idle connections kept: enough for the requests being handled at once (more are opened on
  // demand), not one per HTTP thread.
  storage::Database db({config.db, 5000, std::min(config.http_threads, 64) + config.workers + 2,
                        static_cast<int64_t>(config.db_max_mb) << 20});
  const int version = db.migrate(storage::builtin_migrations(db.dialect()));

  jobs::QueueOptions qo;
  qo.workers = config.workers;
  qo.lease_ms = config.lease_s * 1000LL;
  qo.heartbeat_ms = std::max<int64_t>(250, qo.lease_ms / 5);
  qo.max_active = config.queue_max;
  qo.max_attempts = config.max_attempts;
  qo.start_deadline_ms = std::llround(config.robot_start_deadline_s * 1000.0);
  qo.retention_ms = static_cast<int64_t>(config.retention_h * 3600e3);
  const std::string solver = !config.solver.empty()
                                 ? config.solver
                                 : (std::filesystem::path(executable_dir) / "optrack-solver").string();
  jobs::RobotService robot(robot_target);
  jobs::TelemetryHub telemetry;
  jobs::JobQueue queue(db, qo, jobs::make_runners(db, {solver, config.solver_timeout_s}, robot, telemetry));

  http::HttpOptions ho;
  ho.host = config.host;
  ho.port = config.port;
  ho.threads = config.http_threads;
  ho.max_body_bytes = static_cast<size_t>(config.max_body_bytes);
  ho.read_timeout_s = config.read_timeout_s;
  ho.write_timeout_s = config.write_timeout_s;
  ho.keepalive_timeout_s = config.keepalive_timeout_s;
  ho.keepalive_max_count = config.keepalive_max_requests;
  ho.request_timeout_s = config.request_timeout_s;
  ho.max_connections_per_client = config.max_connections_per_client;
  ho.max_sse_streams = config.max_sse_streams;
  ho.api_token = config.api_token;
  // Ready: the workers run and the database answers (asked at most once a second; PostgreSQL
  // down made /readyz say ready while every write answered 503, outside check).
  std::mutex ready_mutex;
  std::chrono::steady_clock::time_point ready_checked{};
  std::atomic<bool> db_reachable{true};
  const auto ready = [&] {
    if (!queue.running()) return false;
    std::unique_lock lock(ready_mutex, std::try_to_lock);
    if (!lock.owns_lock()) return db_reachable.load();  // another request is asking; its answer stands
    const auto now = std::chrono::steady_clock::now();
    if (now - ready_checked >= std::chrono::seconds(1)) {
      db_reachable = db.reachable();
      ready_checked = now;
    }
    return db_reachable.load();
  };
  http::HttpServer server(ho, http::Services{db, queue, robot, telemetry, ready});
  const int port = server.bind();
  const std::string url = "http://" + config.host + ":" + std::to_string(port);
  // The local e-stop latch file (docs/api.md, "The e-stop's latch"): beside the SQLite file,
  // or as configured; a PostgreSQL node without one uses data/optrackd.estop.
  std::string latch_file = config.estop_latch_file;
  if (latch_file.empty()) latch_file = storage::is_postgres_url(config.db) ? "data/optrackd.estop" : config.db + ".estop";
  if (const std::filesystem::path lf(latch_file); lf.has_parent_path()) std::filesystem::create_directories(lf.parent_path());
  jobs::RobotNode robot_node(db, robot, queue, {config.robot_owner, queue.owner(), url, qo.lease_ms, latch_file});
  robot_node.start();
  queue.start();

  std::thread signal_thread([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    log::Line(log::Level::kInfo, "server").field("state", "draining")
        .field("signal", sig == SIGINT ? "SIGINT" : "SIGTERM");
    // The listener stays open through the drain: /readyz answers 503 draining, and an e-stop
    // is taken, kept and stored until the process can no longer act (its sessions ended, its
    // e-stops stored or in the latch file, the robot given up); then it closes, and only the
    // threads' joins and the database's close remain.
    server.set_draining(true);
    queue.stop();   // running jobs are asked to stop and handed back to the queue
    (void)robot_node.flush(std::chrono::seconds(2));  // a latch not stored by then stays in the file
    robot_node.give_up();
    server.stop();
  });
  std::cout << "listening on " << url << std::endl;
  log::Line(log::Level::kInfo, "server").field("state", "listening").field("url", url)
      .field("schema", version).field("db", storage::describe_location(config.db)).field("workers", config.workers)
      .field("pid", static_cast<long long>(::getpid()))
      .field("robot", robot_target.egm() ? "egm " + robot_target.egm_host + ":" + std::to_string(robot_target.egm_port)
                                         : std::string("embedded"));
  server.run();
  // run() also returns if listening failed; make sure the signal thread ends either way.
  pthread_kill(signal_thread.native_handle(), SIGTERM);
  signal_thread.join();
  queue.stop();
  log::Line(log::Level::kInfo, "server").field("state", "stopped");
  return 0;
}

}  // namespace optrack::server::app
