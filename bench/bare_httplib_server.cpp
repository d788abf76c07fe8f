// The reference of bench/http_bench.sh: a bare cpp-httplib server that answers
// GET /v1/jobs/{id} with a fixed body (the bytes optrackd served for the same request), with
// optrackd's connection settings (TCP_NODELAY, SO_REUSEADDR only, the same keep-alive timeout
// and count, a listen backlog of SOMAXCONN) and httplib's own fixed thread pool. Status reads
// of optrackd are reported as a ratio against it, measured in the same run.
//   bare_httplib_server BODY_FILE [THREADS] [KEEPALIVE_MAX]
//                                  (prints "listening on http://127.0.0.1:PORT"; KEEPALIVE_MAX:
//                                  requests per connection, optrackd's keepalive_max_requests)
#include <httplib.h>
#include <sys/socket.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: bare_httplib_server BODY_FILE [THREADS] [KEEPALIVE_MAX]\n";
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  if (!in) {
    std::cerr << "cannot read " << argv[1] << "\n";
    return 2;
  }
  std::ostringstream text;
  text << in.rdbuf();
  const std::string body = text.str();
  const int threads = argc > 2 ? std::atoi(argv[2]) : 64;
  const int keepalive_max = argc > 3 ? std::atoi(argv[3]) : 1000;

  httplib::Server server;
  server.new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
  server.set_tcp_nodelay(true);
  server.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  server.set_keep_alive_timeout(2);
  server.set_keep_alive_max_count(static_cast<size_t>(keepalive_max));
  server.Get("/v1/jobs/([0-9a-f-]+)", [&body](const httplib::Request&, httplib::Response& res) {
    res.set_content(body, "application/json");
  });
  server.Get("/livez", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("{\"status\":\"alive\"}", "application/json");
  });
  const int port = server.bind_to_any_port("127.0.0.1");
  if (port < 0) {
    std::cerr << "cannot bind\n";
    return 1;
  }
  // The backlog optrackd sets (Debian's httplib compiles in 5); Linux updates it in place.
  // httplib 0.11 keeps the listening socket in a protected member: find it by its port.
  for (int fd = 3; fd < 1024; ++fd) {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    int listening = 0;
    socklen_t optlen = sizeof listening;
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0 &&
        ::getsockopt(fd, SOL_SOCKET, SO_ACCEPTCONN, &listening, &optlen) == 0 && listening) {
      ::listen(fd, SOMAXCONN);
    }
  }
  std::printf("listening on http://127.0.0.1:%d\n", port);
  std::fflush(stdout);
  server.listen_after_bind();
  return 0;
}
