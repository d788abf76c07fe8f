// The second reference of bench/startup_bench.sh: the start-up of any C++ program that uses the
// standard library (libstdc++, libm and libgcc_s loaded, iostreams initialised), linked to the
// same engine. The first reference (startup_reference.cpp) loads libc only.
#include <iostream>
#include <string>

#include "optrack/engine/problem.hpp"

int main(int argc, char**) {
  const std::string status = optrack::engine::to_string(optrack::engine::SolveStatus::kOptimal);
  if (argc > 1) std::cout << status << "\n";
  return 0;
}
