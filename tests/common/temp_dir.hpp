#pragma once
// A fresh temporary directory per call (pid and a clock tick in its name), for tests that need
// real files; the test removes it.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>

namespace optrack::testing {

inline std::filesystem::path temp_dir(const std::string& tag) {
  auto base = std::filesystem::temp_directory_path() /
              ("optrack-" + tag + "-" + std::to_string(::getpid()) + "-" +
               std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
  std::filesystem::create_directories(base);
  return base;
}

}  // namespace optrack::testing
