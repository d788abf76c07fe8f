// optrack-solver: runs one solve in its own process, so that Ipopt/MUMPS (not thread-safe,
// and able to abort its process) can never take the server down.
//
// Protocol (line-oriented JSON over stdin/stdout):
//   parent → child: one line, the problem JSON (a problem file / optimisation request with
//                   the samples inline); later the line "cancel" (or EOF) stops the solve.
//   child → parent: zero or more {"progress": {"fraction", "iteration"}} lines, then exactly
//                   one {"result": <full result>} or {"error": <problem details>} line.
// Exit code 0 whenever a result or error line was written.
#include <atomic>
#include <iostream>
#include <mutex>
#include <string>
#include <thread>

#include "optrack/api/problem_details.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"

namespace {

const char* kHelp =
    "usage: optrack-solver < REQUEST\n\n"
    "Runs one optimisation in its own process; optrackd starts it for every optimisation job,\n"
    "so that the solver (Ipopt/MUMPS, not thread-safe, able to abort its process) can never take\n"
    "the server down. Not meant to be run by hand, but it can be:\n\n"
    "  stdin:  one line, the problem as JSON (a problem file, docs/formats.md §2, with the samples\n"
    "          inline); later the line \"cancel\" (or end of input) stops the solve.\n"
    "  stdout: zero or more {\"progress\": {\"fraction\", \"iteration\"}} lines, then exactly one\n"
    "          {\"result\": RESULT} or {\"error\": PROBLEM_DETAILS} line.\n\n"
    "Exit status: 0 when a result or error line was written, 2 no input.\n"
    "Example (stdin kept open for the solve, since end of input cancels it):\n"
    "  (jq -c . reference/R2.json; sleep 3) | build/release/bin/optrack-solver | tail -1 |\n"
    "    jq .result.solution.traverse_time_s\n";

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1) {
    const std::string a = argv[1];
    const bool help = a == "--help" || a == "-h";
    (help ? std::cout : std::cerr) << kHelp;
    return help ? 0 : 2;
  }
  std::ios::sync_with_stdio(false);
  std::string line;
  if (!std::getline(std::cin, line)) return 2;
  std::atomic<bool> cancel{false};
  // Watches stdin for "cancel" or EOF (the parent died or gave up) for the whole solve.
  // Joined after the solve: it ends at EOF, which the parent sends by closing the pipe once
  // it has read the result line.
  std::thread watcher([&cancel] {
    std::string cmd;
    while (std::getline(std::cin, cmd)) {
      if (cmd == "cancel") break;
    }
    cancel = true;
  });
  std::mutex out_mutex;
  auto emit = [&out_mutex](const nlohmann::json& j) {
    std::lock_guard lock(out_mutex);
    std::cout << j.dump() << '\n' << std::flush;
  };
  try {
    const auto request = nlohmann::json::parse(line);
    const auto parsed = optrack::api::parse_problem(request);
    const auto out = optrack::api::solve_request(parsed, [&](double fraction, int iteration) {
      emit({{"progress", {{"fraction", fraction}, {"iteration", iteration}}}});
      return !cancel.load();
    });
    emit({{"result", out.full(request, parsed)}});
  } catch (const optrack::api::ValidationError& e) {
    emit({{"error", optrack::api::validation_problem(e.errors()).to_json()}});
  } catch (const std::exception& e) {
    emit({{"error", optrack::api::ProblemDetails{500, "solver_error", "Solver error", e.what(), {}}.to_json()}});
  }
  watcher.join();
  return 0;
}
