#pragma once
// A real PostgreSQL server for tests: Debian's initdb and postgres (found under
// /usr/lib/postgresql/<version>/bin, never on PATH) in a temporary folder, listening on
// 127.0.0.1 at a free port, its Unix socket inside the folder, stopped and removed by the
// destructor. As root (CI containers), initdb refuses to run: the server's processes then run
// as the `postgres` user (Debian's postgresql package makes it), else as `nobody`.
//
// The server is the test's child process (not daemonised by pg_ctl), in a process group of its
// own, with a parent-death signal: even a test that crashes leaves no server behind. Its log
// is read until it says it accepts connections (no polling, no sleep).
#include <sys/types.h>

#include <filesystem>
#include <memory>
#include <string>
#include <thread>

namespace optrack::testing {

class PostgresServer {
 public:
  /// initdb + start; throws std::runtime_error saying why not (with the server's log).
  PostgresServer();
  ~PostgresServer();
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  int port() const { return port_; }
  /// The libpq URL of database `name` on this server.
  std::string url(const std::string& name = "postgres") const;
  /// Creates an empty database (a fresh name each call) and returns its URL.
  std::string create_database(const std::string& tag);
  /// Where initdb and postgres were found.
  const std::filesystem::path& bindir() const { return bindir_; }

  /// The server shared by the tests of this process: started at first use, stopped at exit.
  static PostgresServer& shared();

 private:
  void start_server();
  std::filesystem::path dir_;
  std::filesystem::path bindir_;
  int port_ = 0;
  pid_t pid_ = -1;
  int log_fd_ = -1;
  std::thread log_drain_;
  int databases_ = 0;
};

}  // namespace optrack::testing
