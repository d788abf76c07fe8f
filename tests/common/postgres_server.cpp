#include "postgres_server.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grp.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace optrack::testing {

namespace {

// Debian installs the server under /usr/lib/postgresql/<major>/bin (PATH may have links, or
// not: a clean Debian 12 has none). The newest major there.
std::filesystem::path find_bindir() {
  std::filesystem::path best;
  int best_major = -1;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/usr/lib/postgresql", ec)) {
    const auto bin = e.path() / "bin";
    if (!std::filesystem::exists(bin / "initdb") || !std::filesystem::exists(bin / "postgres")) continue;
    const int major = std::atoi(e.path().filename().c_str());
    if (major > best_major) {
      best_major = major;
      best = bin;
    }
  }
  if (best.empty()) {
    throw std::runtime_error(
        "no PostgreSQL server under /usr/lib/postgresql/*/bin (initdb, postgres): "
        "scripts/install-deps.sh installs Debian's postgresql");
  }
  return best;
}

// Who the server runs as: this process's user, unless that is root (initdb and postgres refuse
// root); then Debian's `postgres` user, else `nobody`.
struct RunAs {
  bool switch_user = false;
  uid_t uid = 0;
  gid_t gid = 0;
};
RunAs run_as() {
  RunAs r;
  if (::geteuid() != 0) return r;
  for (const char* name : {"postgres", "nobody"}) {
    if (const passwd* pw = ::getpwnam(name)) {
      r.switch_user = true;
      r.uid = pw->pw_uid;
      r.gid = pw->pw_gid;
      return r;
    }
  }
  throw std::runtime_error("running as root and neither user 'postgres' nor 'nobody' exists");
}

int free_loopback_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (s < 0 || ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    if (s >= 0) ::close(s);
    throw std::runtime_error(std::string("no free loopback port: ") + std::strerror(errno));
  }
  ::close(s);
  return ntohs(a.sin_port);
}

struct Child {
  pid_t pid;
  int out;  ///< its stdout and stderr
};

// fork + exec with stdout/stderr into a pipe, in a new process group, as `as`, killed when
// this thread dies (PR_SET_PDEATHSIG, set after the user switch, which would clear it).
Child spawn(const std::vector<std::string>& argv, const RunAs& as) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  char env0[] = "PATH=/usr/bin:/bin";
  char env1[] = "LC_ALL=C";
  char* env[] = {env0, env1, nullptr};
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe");
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork");
  if (pid == 0) {
    // Only async-signal-safe calls until exec.
    ::setpgid(0, 0);
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0) ::dup2(null_fd, 0);
    if (as.switch_user && (::setgroups(0, nullptr) != 0 || ::setgid(as.gid) != 0 || ::setuid(as.uid) != 0)) {
      ::_exit(126);
    }
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(125);
    ::execve(args[0], args.data(), env);
    ::_exit(127);
  }
  ::close(fds[1]);
  return {pid, fds[0]};
}

std::string read_all(int fd) {
  std::string out;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n > 0) {
      out.append(buf, static_cast<size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      return out;
    }
  }
}

int wait_exit(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

void chown_to(const std::filesystem::path& p, const RunAs& as) {
  if (as.switch_user && ::chown(p.c_str(), as.uid, as.gid) != 0) {
    throw std::runtime_error("chown " + p.string() + ": " + std::strerror(errno));
  }
}

// The folders of test processes that are gone (a crashed test leaves its folder; its server
// died with it, by the parent-death signal).
void remove_stale_folders() {
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::temp_directory_path(), ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("optrack-pg-", 0) != 0) continue;
    const int pid = std::atoi(name.c_str() + std::strlen("optrack-pg-"));
    if (pid > 0 && ::kill(pid, 0) != 0 && errno == ESRCH) std::filesystem::remove_all(e.path(), ec);
  }
}

}  // namespace

PostgresServer::PostgresServer() : bindir_(find_bindir()) {
  remove_stale_folders();
  const RunAs as = run_as();
  dir_ = std::filesystem::temp_directory_path() /
         ("optrack-pg-" + std::to_string(::getpid()) + "-" +
          std::to_string(std::chrono::steady_clock::now().time_since_epoch().count() % 1000000000));
  std::filesystem::create_directories(dir_ / "sock");
  std::filesystem::permissions(dir_, std::filesystem::perms::owner_all | std::filesystem::perms::group_exec |
                                         std::filesystem::perms::others_exec);
  chown_to(dir_, as);
  chown_to(dir_ / "sock", as);
  try {
    const Child initdb = spawn({(bindir_ / "initdb").string(), "-D", (dir_ / "data").string(), "-U", "optrack",
                                "-A", "trust", "-E", "UTF8", "--no-locale", "--no-sync", "--no-instructions"},
                               as);
    const std::string out = read_all(initdb.out);
    ::close(initdb.out);
    if (const int rc = wait_exit(initdb.pid); rc != 0) {
      throw std::runtime_error("initdb exited " + std::to_string(rc) + ":\n" + out);
    }
    start_server();
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
    throw;
  }
}

void PostgresServer::start_server() {
  const RunAs as = run_as();
  std::string log;
  // A port found free may be taken before the server binds it: then another one.
  for (int tries = 0; tries < 5; ++tries) {
    port_ = free_loopback_port();
    const Child server = spawn({(bindir_ / "postgres").string(), "-D", (dir_ / "data").string(), "-p",
                                std::to_string(port_), "-c", "listen_addresses=127.0.0.1", "-c",
                                "unix_socket_directories=" + (dir_ / "sock").string(), "-c",
                                "max_connections=200"},
                               as);
    // Its log until it is ready (or it exits: end of file).
    log.clear();
    bool ready = false;
    char buf[4096];
    for (;;) {
      const ssize_t n = ::read(server.out, buf, sizeof buf);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      log.append(buf, static_cast<size_t>(n));
      if (log.find("database system is ready to accept connections") != std::string::npos) {
        ready = true;
        break;
      }
    }
    if (ready) {
      pid_ = server.pid;
      log_fd_ = server.out;
      // The rest of its log goes to a file (a full pipe would stall the server).
      log_drain_ = std::thread([fd = log_fd_, path = dir_ / "postgres.log", head = log] {
        std::ofstream f(path);
        f << head;
        char b[4096];
        for (;;) {
          const ssize_t n = ::read(fd, b, sizeof b);
          if (n < 0 && errno == EINTR) continue;
          if (n <= 0) break;
          f.write(b, n);
          f.flush();
        }
      });
      return;
    }
    ::close(server.out);
    ::kill(-server.pid, SIGKILL);
    wait_exit(server.pid);
    if (log.find("Address already in use") == std::string::npos) break;
  }
  throw std::runtime_error("postgres did not start:\n" + log);
}

PostgresServer::~PostgresServer() {
  if (pid_ > 0) {
    // Immediate shutdown of the whole group (postmaster and backends), then anything left.
    ::kill(-pid_, SIGQUIT);
    wait_exit(pid_);
    ::kill(-pid_, SIGKILL);
  }
  if (log_drain_.joinable()) log_drain_.join();
  if (log_fd_ >= 0) ::close(log_fd_);
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

std::string PostgresServer::url(const std::string& name) const {
  return "postgresql://optrack@127.0.0.1:" + std::to_string(port_) + "/" + name;
}

std::string PostgresServer::create_database(const std::string& tag) {
  std::string name = "t" + std::to_string(++databases_) + "_";
  for (const char ch : tag) name += std::isalnum(static_cast<unsigned char>(ch)) ? static_cast<char>(std::tolower(ch)) : '_';
  name = name.substr(0, 60);
  PGconn* c = PQconnectdb(url().c_str());
  if (PQstatus(c) != CONNECTION_OK) {
    const std::string err = PQerrorMessage(c);
    PQfinish(c);
    throw std::runtime_error("connect to the test server: " + err);
  }
  PGresult* r = PQexec(c, ("CREATE DATABASE " + name).c_str());
  const bool ok = PQresultStatus(r) == PGRES_COMMAND_OK;
  const std::string err = PQerrorMessage(c);
  PQclear(r);
  PQfinish(c);
  if (!ok) throw std::runtime_error("CREATE DATABASE " + name + ": " + err);
  return url(name);
}

PostgresServer& PostgresServer::shared() {
  static PostgresServer server;
  return server;
}

}  // namespace optrack::testing
