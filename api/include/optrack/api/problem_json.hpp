#pragma once
// Problem files (docs/formats.md §2) and solve results (docs/formats.md §6) <-> JSON.
#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "optrack/api/path_json.hpp"
#include "optrack/api/validation.hpp"
#include "optrack/engine/problem.hpp"
#include "optrack/engine/robot.hpp"
#include "optrack/engine/solve.hpp"


namespace optrack::api {

/// A validated problem file / optimisation request, ready for the engine.
struct ProblemRequest {
  std::string name;
  PathSamples samples;
  engine::Problem problem;
  engine::SolveOptions options;
  double sample_period_s = 0.004;  ///< trajectory sample period [s]
  double path_smoothing = 0.0;     ///< spline smoothing weight (0 = interpolating)
  std::string model_kind;          ///< "none" | "constant" | "rigid_body"
  std::string robot_name;          ///< for rigid_body
};

/// Parses and validates a problem file or a POST /v1/optimisations body (docs/formats.md §2).
/// When `samples` is given (a stored path), the body's own q/s/t are not required. A body with
/// no model and no limits is solved for the built-in IRB140 with its own limits; a rigid-body
/// model without limit vectors uses the robot's limits (times the scales). Throws
/// ValidationError listing every problem with a JSON pointer (e.g. "/limits/torque_max/3").
ProblemRequest parse_problem(const nlohmann::json& j, const PathSamples* samples = nullptr);

/// Small result summary (also stored on the job row; docs/formats.md §6.2).
nlohmann::json summary_json(const engine::SolveResult& result, double solve_time_s);
/// s-domain profile: s, x, sdot, sddot, t, tau (per node), active constraint.
nlohmann::json profile_json(const engine::SolveResult& result);
std::string profile_csv(const engine::SolveResult& result);
/// Most nodes of the stored pure profile (solution.pure_profile, docs/formats.md §6.1).
inline constexpr std::size_t kPureProfileNodes = 501;
/// With derivative weighting, the pure time-optimal profile as {"s", "sdot", "sddot"},
/// decimated to at most kPureProfileNodes nodes (the first and the last kept).
nlohmann::json pure_profile_json(const engine::Profile& pure);
nlohmann::json trajectory_json(const engine::Trajectory& trajectory, double dt);
std::string trajectory_csv(const engine::Trajectory& trajectory);

/// A trajectory written in pieces, for a streamed download: the pieces together are the same
/// bytes as trajectory_json(trajectory, dt).dump() or trajectory_csv(trajectory), and no piece
/// holds more than `rows_per_piece` samples, so that a large download never sits in memory
/// as one string.
class TrajectoryStream {
 public:
  enum class Format { kJson, kCsv };
  TrajectoryStream(engine::Trajectory trajectory, double dt, Format format,
                   std::size_t rows_per_piece = 1000);
  /// The next piece; empty once everything was written.
  std::string next();

 private:
  std::string json_piece();
  engine::Trajectory tr_;
  double dt_;
  Format format_;
  std::size_t rows_;
  int section_ = -1;       // JSON: -1 before the start, then q, qd, qdd, t, tau, end
  std::size_t next_row_ = 0;
  bool finished_ = false;
};
/// The complete result: the problem as solved (the request with its samples, model, limits,
/// options) and the solution, so that later steps need nothing else.
nlohmann::json full_result_json(const nlohmann::json& request, const ProblemRequest& parsed,
                                const engine::SolveResult& result, double solve_time_s);
/// The "problem" member of full_result_json: the problem as solved. `request` by value: a
/// caller done with its request moves it in rather than having it copied.
nlohmann::json solved_problem_json(nlohmann::json request, const ProblemRequest& parsed);
/// Reads back the solution part of full_result_json (for downloads and tracking). With
/// `profile`, the solution's profile is that one (it has no "profile" member then).
engine::SolveResult solution_from_json(const nlohmann::json& solution, const engine::Profile* profile = nullptr);

}  // namespace optrack::api
