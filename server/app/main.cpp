// optrackd: the optrack server.
#include <unistd.h>

#include <filesystem>
#include <iostream>
#include <vector>

#include "app.hpp"
#include "config.hpp"
#include "log.hpp"

int main(int argc, char** argv) {
  using namespace optrack::server::app;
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
    configure_log(config);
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
