#include "app.hpp"

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <pthread.h>
#include <thread>

#include "database.hpp"
#include "http_server.hpp"
#include "job_queue.hpp"
#include "robot_service.hpp"
#include "runners.hpp"

namespace optrack::server::app {

namespace {

bool is_loopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

}  // namespace

int run_server(const Config& config, const std::string& executable_dir) {
  if (!is_loopback(config.host) && config.api_token.empty() && !config.allow_remote_without_token) {
    std::cerr << "optrackd: refusing to listen on " << config.host
              << " without an API token; set --api-token or --allow-remote-without-token true\n";
    return 2;
  }
  // Block the termination signals in every thread; one thread waits for them (sigwait), so
  // that PID 1 in a container also stops cleanly (notes/api.md §2.3).
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  const std::filesystem::path db_path(config.db);
  if (db_path.has_parent_path()) std::filesystem::create_directories(db_path.parent_path());
  storage::Database db({config.db, 5000, config.http_threads + config.workers + 2});
  const int version = db.migrate(storage::builtin_migrations());

  jobs::QueueOptions qo;
  qo.workers = config.workers;
  qo.lease_ms = config.lease_s * 1000LL;
  qo.heartbeat_ms = std::max<int64_t>(250, qo.lease_ms / 5);
  qo.max_active = config.queue_max;
  qo.max_attempts = config.max_attempts;
  qo.retention_ms = static_cast<int64_t>(config.retention_h * 3600e3);
  const std::string solver = !config.solver.empty()
                                 ? config.solver
                                 : (std::filesystem::path(executable_dir) / "optrack-solver").string();
  jobs::RobotService robot;
  jobs::TelemetryHub telemetry;
  jobs::JobQueue queue(db, qo, jobs::make_runners(db, {solver}, robot, telemetry));

  http::HttpOptions ho;
  ho.host = config.host;
  ho.port = config.port;
  ho.threads = config.http_threads;
  ho.max_body_bytes = static_cast<size_t>(config.max_body_bytes);
  ho.read_timeout_s = config.read_timeout_s;
  ho.write_timeout_s = config.write_timeout_s;
  ho.keepalive_timeout_s = config.keepalive_timeout_s;
  ho.max_sse_streams = config.max_sse_streams;
  ho.api_token = config.api_token;
  http::HttpServer server(ho, http::Services{db, queue, robot, telemetry, [&queue] { return queue.running(); }});
  const int port = server.bind();
  queue.start();

  std::thread signal_thread([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    std::cerr << "optrackd: signal " << sig << ", draining\n";
    server.set_draining(true);
    queue.stop();   // running jobs are asked to stop and handed back to the queue
    server.stop();
  });
  std::cout << "listening on http://" << config.host << ":" << port << std::endl;
  std::cerr << "optrackd: schema v" << version << ", db " << config.db << ", " << config.workers
            << " workers\n";
  server.run();
  // run() also returns if listening failed; make sure the signal thread ends either way.
  pthread_kill(signal_thread.native_handle(), SIGTERM);
  signal_thread.join();
  queue.stop();
  std::cerr << "optrackd: stopped\n";
  return 0;
}

}  // namespace optrack::server::app
