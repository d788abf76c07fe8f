// optrackd: the optrack server.
#include <malloc.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <vector>

#include "app.hpp"
#include "config.hpp"
#include "log.hpp"

int main(int argc, char** argv) {
  using namespace optrack::server::app;
  // glibc's allocator for a long-running server with many threads (docs/architecture.md
  // §5.7): two arenas instead of 8 per core, and free memory above 1 MiB at the top of a heap
  // given back. Measured with bench/soak.py: RSS 106 MB after ten batteries and 265 MB after
  // a minute of soak with the defaults; 44 MB and 52-64 MB with these. The MALLOC_* variables
  // still override them.
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) mallopt(M_ARENA_MAX, 2);
  if (std::getenv("MALLOC_TRIM_THRESHOLD_") == nullptr) mallopt(M_TRIM_THRESHOLD, 1 << 20);
  try {
    Config config;
    std::string help;
    if (!load_config(std::vector<std::string>(argv + 1, argv + argc), config, help)) {
      // One write: `optrackd --help | grep -q ...` must not die of SIGPIPE half-way.
      for (size_t done = 0; done < help.size();) {
        const ssize_t n = ::write(STDOUT_FILENO, help.data() + done, help.size() - done);
        if (n <= 0) return 1;
        done += static_cast<size_t>(n);
      }
      return 0;
    }
    // The token's value in argv is overwritten in place, so that /proc/PID/cmdline (ps, top)
    // no longer shows it once the configuration is read; there is a window before this.
    bool token_flag = false;
    for (int i = 1; i < argc; ++i) {
      char* value = nullptr;
      if (std::strcmp(argv[i], "--api-token") == 0 && i + 1 < argc) {
        value = argv[i + 1];
      } else if (std::strncmp(argv[i], "--api-token=", 12) == 0) {
        value = argv[i] + 12;
      }
      if (value != nullptr) {
        std::memset(value, 'x', std::strlen(value));
        token_flag = true;
      }
    }
    configure_log(config);
    if (token_flag) {
      optrack::server::log::Line(optrack::server::log::Level::kWarn, "server")
          .field("msg", "--api-token on the command line is visible in the process list until "
                        "start-up; use --api-token-file or OPTRACK_API_TOKEN");
    }
    const auto exe_dir = std::filesystem::canonical("/proc/self/exe").parent_path().string();
    return run_server(config, exe_dir);
  } catch (const ConfigError& e) {
    std::cerr << "optrackd: " << e.what() << "\n";  // before the log is set up
    return 2;
  } catch (const std::exception& e) {
    optrack::server::log::Line(optrack::server::log::Level::kError, "server")
        .field("msg", "fatal").field("error", e.what());
    return 1;
  }
}
