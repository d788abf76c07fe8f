#pragma once
// The boundary between the collocation (engine) and Ipopt. Ipopt, MUMPS and their libraries
// (a dozen shared objects) are linked into a module of their own, liboptrack_ipopt.so, which
// the engine loads (dlopen) the first time a collocation solve runs: programs that never run
// one (the CLI's other commands, optrackd, which solves in child processes) do not pay for
// loading them at start-up. The module sees the transcription only through the virtual calls
// of NlpEvaluator, so it needs no symbol of the engine.
#include <string>
#include <vector>

#include "optrack/engine/problem.hpp"
#include "radau_transcription.hpp"

namespace optrack::engine::internal {

/// One NLP as Ipopt's TNLP asks for it (C-style indices, z = all variables).
class NlpEvaluator {
 public:
  virtual ~NlpEvaluator() = default;
  virtual int num_variables() const = 0;
  virtual int num_constraints() const = 0;
  virtual const std::vector<SparseIndex>& jacobian_structure() const = 0;
  virtual const std::vector<SparseIndex>& hessian_structure() const = 0;
  virtual void bounds(double* z_lower, double* z_upper, double* g_lower, double* g_upper) const = 0;
  virtual void scaling(double* z_scale, double* g_scale) const = 0;
  virtual const std::vector<double>& starting_point() const = 0;
  virtual bool objective(const double* z, double& f) const = 0;
  virtual bool gradient(const double* z, double* grad) const = 0;
  virtual void constraints(const double* z, double* g) const = 0;
  virtual void jacobian(const double* z, double* values) const = 0;
  virtual bool hessian(const double* z, double obj_factor, const double* lambda, double* values) const = 0;
  /// Once per iteration with the barrier parameter; false stops the solve (User_Requested_Stop).
  virtual bool iteration(int iter, double mu) = 0;
};

struct IpoptSettings {
  double tolerance = 1e-8;
  int max_iterations = 3000;
  double max_cpu_time_s = 1e6;
  double obj_scale = 1.0;
  bool linear_constraints = false;  ///< every constraint linear (jac_c/d_constant)
  bool mehrotra = false;            ///< Mehrotra's predictor-corrector
};

struct IpoptRun {
  SolveStatus status = SolveStatus::kNumericalError;  ///< Ipopt's return code mapped
  std::string status_name = "Internal_Error";         ///< Ipopt's return code
  int iterations = 0;
  double cpu_time_s = 0.0;
  std::vector<double> z;  ///< final iterate (empty if Ipopt never reported one)
};

/// The module's one entry point, `optrack_run_ipopt`: one complete Ipopt lifecycle. The
/// caller holds ipopt_lifecycle_mutex() (ipopt_guard.hpp).
using RunIpoptFn = void (*)(NlpEvaluator& nlp, const IpoptSettings& settings, IpoptRun& run);
inline constexpr const char* kIpoptModuleFile = "liboptrack_ipopt.so";
inline constexpr const char* kIpoptModuleEntry = "optrack_run_ipopt";

}  // namespace optrack::engine::internal
