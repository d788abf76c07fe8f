// optrackd: the optrack server.
#include <filesystem>
#include <iostream>
#include <vector>

#include "app.hpp"
#include "config.hpp"

int main(int argc, char** argv) {
  using namespace optrack::server::app;
  try {
    Config config;
    std::string help;
    if (!load_config(std::vector<std::string>(argv + 1, argv + argc), config, help)) {
      std::cout << help;
      return 0;
    }
    const auto exe_dir = std::filesystem::canonical("/proc/self/exe").parent_path().string();
    return run_server(config, exe_dir);
  } catch (const ConfigError& e) {
    std::cerr << "optrackd: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "optrackd: fatal: " << e.what() << "\n";
    return 1;
  }
}
