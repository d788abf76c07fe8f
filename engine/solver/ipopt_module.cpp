// liboptrack_ipopt.so (ipopt_module.hpp): Ipopt's TNLP over an NlpEvaluator, the options of
// optrack's collocation solves, and the one place Ipopt's return codes become SolveStatus.
#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <algorithm>

#include "ipopt_module.hpp"

namespace optrack::engine::internal {

namespace {

SolveStatus map_status(Ipopt::ApplicationReturnStatus status) {
  switch (status) {
    case Ipopt::Solve_Succeeded:
    case Ipopt::Solved_To_Acceptable_Level: return SolveStatus::kOptimal;
    case Ipopt::Infeasible_Problem_Detected: return SolveStatus::kInfeasible;
    case Ipopt::Maximum_Iterations_Exceeded: return SolveStatus::kIterationLimit;
    case Ipopt::Maximum_CpuTime_Exceeded: return SolveStatus::kTimeLimit;
    case Ipopt::User_Requested_Stop: return SolveStatus::kCancelled;
    default: return SolveStatus::kNumericalError;
  }
}

const char* ipopt_status_name(Ipopt::ApplicationReturnStatus status) {
  switch (status) {
    case Ipopt::Solve_Succeeded: return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level: return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected: return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small: return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates: return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop: return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found: return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded: return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed: return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation: return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded: return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom: return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition: return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option: return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected: return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception: return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown: return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory: return "Insufficient_Memory";
    case Ipopt::Internal_Error: return "Internal_Error";
  }
  return "Unknown_Ipopt_Status";
}

void copy_structure(const std::vector<SparseIndex>& s, Ipopt::Index* i_row, Ipopt::Index* j_col) {
  for (std::size_t k = 0; k < s.size(); ++k) {
    i_row[k] = s[k].row;
    j_col[k] = s[k].col;
  }
}

class EvaluatorTnlp final : public Ipopt::TNLP {
 public:
  EvaluatorTnlp(NlpEvaluator& nlp, double obj_scale, IpoptRun& run) : nlp_(nlp), obj_scale_(obj_scale), run_(run) {}

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g,
                    Ipopt::Index& nnz_h_lag, IndexStyleEnum& index_style) override {
    n = nlp_.num_variables();
    m = nlp_.num_constraints();
    nnz_jac_g = static_cast<Ipopt::Index>(nlp_.jacobian_structure().size());
    nnz_h_lag = static_cast<Ipopt::Index>(nlp_.hessian_structure().size());
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override {
    nlp_.bounds(x_l, x_u, g_l, g_u);
    return true;
  }

  bool get_scaling_parameters(Ipopt::Number& obj_scaling, bool& use_x_scaling, Ipopt::Index,
                              Ipopt::Number* x_scaling, bool& use_g_scaling, Ipopt::Index,
                              Ipopt::Number* g_scaling) override {
    obj_scaling = obj_scale_;
    use_x_scaling = true;
    use_g_scaling = true;
    nlp_.scaling(x_scaling, g_scaling);
    return true;
  }

  bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool init_z,
                          Ipopt::Number*, Ipopt::Number*, Ipopt::Index, bool init_lambda,
                          Ipopt::Number*) override {
    // Primal warm start only: passing the pure solve's multipliers to the weighted solve
    // (warm_start_init_point) saved 3 of 33 iterations on R2, not worth the state.
    if (!init_x || init_z || init_lambda) return false;
    const auto& z0 = nlp_.starting_point();
    std::copy(z0.begin(), z0.begin() + n, x);
    return true;
  }

  bool eval_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number& obj_value) override {
    return nlp_.objective(x, obj_value);
  }
  bool eval_grad_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number* grad) override {
    return nlp_.gradient(x, grad);
  }
  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index,
              Ipopt::Number* g) override {
    nlp_.constraints(x, g);
    return true;
  }
  bool eval_jac_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Index,
                  Ipopt::Index* i_row, Ipopt::Index* j_col, Ipopt::Number* values) override {
    if (values == nullptr) {
      copy_structure(nlp_.jacobian_structure(), i_row, j_col);
    } else {
      nlp_.jacobian(x, values);
    }
    return true;
  }
  bool eval_h(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number obj_factor,
              Ipopt::Index, const Ipopt::Number* lambda, bool, Ipopt::Index,
              Ipopt::Index* i_row, Ipopt::Index* j_col, Ipopt::Number* values) override {
    if (values == nullptr) {
      copy_structure(nlp_.hessian_structure(), i_row, j_col);
      return true;
    }
    return nlp_.hessian(x, obj_factor, lambda, values);
  }

  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Index,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Number,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    run_.z.assign(x, x + n);
  }

  // Progress and cancellation: returning false makes Ipopt stop with User_Requested_Stop.
  bool intermediate_callback(Ipopt::AlgorithmMode, Ipopt::Index iter, Ipopt::Number,
                             Ipopt::Number, Ipopt::Number, Ipopt::Number mu, Ipopt::Number,
                             Ipopt::Number, Ipopt::Number, Ipopt::Number, Ipopt::Index,
                             const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    return nlp_.iteration(iter, mu);
  }

 private:
  NlpEvaluator& nlp_;
  double obj_scale_;
  IpoptRun& run_;
};

}  // namespace

}  // namespace optrack::engine::internal

extern "C" __attribute__((visibility("default"))) void optrack_run_ipopt(
    optrack::engine::internal::NlpEvaluator& nlp, const optrack::engine::internal::IpoptSettings& settings,
    optrack::engine::internal::IpoptRun& run) {
  using namespace optrack::engine::internal;
  Ipopt::ApplicationReturnStatus status = Ipopt::Internal_Error;
  {
    // No console journal at all: the library never prints, whatever an options file or
    // Ipopt's banner (J_INSUPPRESSIBLE) would do. print_level 0 and sb=yes on top.
    Ipopt::SmartPtr<Ipopt::IpoptApplication> app =
        new Ipopt::IpoptApplication(/*create_console_out=*/false);
    Ipopt::SmartPtr<Ipopt::TNLP> tnlp = new EvaluatorTnlp(nlp, settings.obj_scale, run);
    Ipopt::OptionsList& o = *app->Options();
    o.SetIntegerValue("print_level", 0);
    o.SetStringValue("sb", "yes");
    o.SetNumericValue("tol", settings.tolerance);
    o.SetIntegerValue("max_iter", settings.max_iterations);
    o.SetNumericValue("max_cpu_time", settings.max_cpu_time_s);
    // bound_relax_factor = 0: Ipopt would otherwise relax x >= 0 to x >= -1e-8 and sqrt(x)
    // becomes NaN (docs/method.md §2.3, Ipopt discussion #440).
    o.SetNumericValue("bound_relax_factor", 0.0);
    o.SetStringValue("mu_strategy", "adaptive");
    o.SetStringValue("nlp_scaling_method", "user-scaling");
    o.SetStringValue("hessian_approximation", "exact");
    // AMD ordering: measured 1.5x faster per iteration than the automatic choice (7) on R2
    // with 200 elements (the KKT matrix is banded along s).
    o.SetIntegerValue("mumps_pivot_order", 0);
    // No forced iterative-refinement step: Ipopt still refines a solve whose residual ratio
    // is above residual_ratio_max (1e-10). On R2 with rho 1e-4 this took the MUMPS back-solves
    // from 49 to 34 per solve (-15 % instructions) with the same 16 iterations and the same
    // time to 4e-16 (docs/method.md §6.2).
    o.SetIntegerValue("min_refinement_steps", 0);
    if (settings.linear_constraints) {
      // Without viscous friction every constraint is linear (docs/method.md §2.3).
      o.SetStringValue("jac_c_constant", "yes");
      o.SetStringValue("jac_d_constant", "yes");
      // A weighted problem without friction is convex and smooth: Mehrotra's predictor-
      // corrector took 16 instead of 21 iterations on R2 (rho 1e-4), 30 % less time.
      if (settings.mehrotra) o.SetStringValue("mehrotra_algorithm", "yes");
    }
    // "" skips reading ./ipopt.opt: the options are exactly the ones above.
    status = app->Initialize(std::string());
    if (status == Ipopt::Solve_Succeeded) {
      status = app->OptimizeTNLP(tnlp);
      const Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics();
      if (Ipopt::IsValid(stats)) {
        run.iterations = stats->IterationCount();
        run.cpu_time_s = stats->TotalCPUTime();
      }
    }
    // Released here, while the caller still holds the lifecycle lock.
    app = nullptr;
    tnlp = nullptr;
  }
  run.status = map_status(status);
  run.status_name = ipopt_status_name(status);
}
