// The reference of bench/startup_bench.sh: a small program linked to the same engine as
// `optrack`, doing nothing but naming one of its functions.
#include <cstdio>

#include "optrack/engine/problem.hpp"

int main(int argc, char**) {
  if (argc > 1) std::puts(optrack::engine::to_string(optrack::engine::SolveStatus::kOptimal));
  return 0;
}
