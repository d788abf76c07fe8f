#pragma once
// Reachability analysis with every row imposed at the nodes (docs/method.md §2.2): u = s̈
// linear in s between nodes, x = ṡ² quadratic, rows lower <= a u + b x + d sqrt(x) <= upper
// at every node on that node's (u_i, x_i). The stage variable is the interval's middle
// Bézier control point z_i = x_i + h_i u_i (x on [s_i, s_{i+1}] is the quadratic Bézier curve
// with control points x_i, z_i, x_{i+1}), so that node i+1's rows are linear in
// (z_i, u_{i+1}) and z_{i+1} = z_i + (h_i + h_{i+1}) u_{i+1}: a one-dimensional reachability
// problem, solved exactly by Fourier-Motzkin projection per stage.
//
// Used by solve_reachability (which chooses and refines the grid) and by the collocation
// solver, which caps x by its own solution to serve it in this representation (§2.3).
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "optrack/engine/constraints.hpp"
#include "optrack/engine/problem.hpp"

namespace optrack::engine::internal {

/// A double as messages print it (%.6g).
std::string format_double(double v);

/// Default grid of reachability (points = intervals + 1).
constexpr int kReachabilityDefaultGrid = 2000;

/// `points` nodes on [0, 1], spacing ∝ sqrt(distance) over the first and last 10 % of the path
/// (docs/method.md §2.2, "Grid").
std::vector<double> graded_grid(int points);

/// The points sorted, those within 1e-9 of the one before dropped, the last set to 1: a grid
/// from a union of grids.
std::vector<double> merged_grid(std::vector<double> points);

/// Where the path stops, f'(s) = 0 for every joint at once, sorted (docs/method.md §2.2,
/// "Paths that stop"): the local minima of max_j |f'_j| on 4000 intervals, narrowed by golden
/// section (max_j |f'_j| is V-shaped there), below 1e-9 of its largest.
std::vector<double> path_stops(const JointPath& path);

/// One row at one node in the node's own variables: lo <= a u + b x + d sqrt(x) <= hi.
struct NodeRow {
  double a = 0.0, b = 0.0, d = 0.0, lo = 0.0, hi = 0.0;
};

/// Memory for arrays of 2 MiB and more, on transparent huge pages where the kernel offers them
/// (madvise mode, Debian's default): a fresh 8 MB row array is then four page faults instead
/// of two thousand (docs/method.md §6.1). Elsewhere ordinary pages.
void* huge_page_allocate(std::size_t bytes);
void huge_page_free(void* p, std::size_t bytes) noexcept;
constexpr std::size_t kHugePageBytes = std::size_t{2} << 20;

template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    return static_cast<T*>(bytes < kHugePageBytes ? ::operator new(bytes) : huge_page_allocate(bytes));
  }
  void deallocate(T* p, std::size_t n) noexcept {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugePageBytes) {
      ::operator delete(p);
    } else {
      huge_page_free(p, bytes);
    }
  }
  friend bool operator==(const HugePageAllocator&, const HugePageAllocator&) { return true; }
};

/// The rows of every node (or midpoint), node-major.
using RowArray = std::vector<NodeRow, HugePageAllocator<NodeRow>>;

/// An upper bound x <= cap(s) on the whole profile (+inf where there is none).
using SpeedCap = std::function<double(double s)>;

/// The grid and everything the passes need that depends on s only: the rows at every node, the
/// velocity rows' bound on x at every node and interval midpoint (evaluated once; refining
/// evaluates only the new points), the rest rows of boundary nodes at rest, and an external cap
/// on x at the nodes and control points.
class NodalGrid {
 public:
  NodalGrid(const PathConstraints& constraints, std::vector<double> s, double x_start,
            double x_end, SpeedCap cap = {});
  /// Hands the row arrays back to this thread's buffer pool (see nodal_reachability.cpp).
  ~NodalGrid();
  NodalGrid(const NodalGrid&) = delete;
  NodalGrid& operator=(const NodalGrid&) = delete;
  /// Splits interval i into pieces[i] equal intervals (1: unchanged; new nodes kept clear of
  /// the zero-inertia roots once keep_clear_of_roots() was called).
  void split(const std::vector<int>& pieces);
  /// Goes back to the nodes given to the constructor, now with every node the grid adds kept
  /// clear of the zero-inertia roots (clear_of_roots in nodal_reachability.cpp). False, and
  /// nothing changed, if it already is or there are no such roots.
  bool keep_clear_of_roots();
  /// Points where the path stops (f' = 0 for every joint at once; docs/method.md §2.2, "Paths
  /// that stop") become nodes (a node within the root merge distance is the stop's), and the
  /// control points of the two intervals beside each are capped by the largest x that node's
  /// rows admit (update_caps in nodal_reachability.cpp). Kept through split() and
  /// keep_clear_of_roots().
  void set_stops(const std::vector<double>& stops);
  /// The stop nodes set_stops made, in s.
  const std::vector<double>& stops() const { return stops_; }

  const PathConstraints& constraints() const { return constraints_; }
  const std::vector<double>& s() const { return s_; }
  int nodes() const { return static_cast<int>(s_.size()); }
  int rows() const { return m_; }
  const NodeRow& row(int node, int k) const { return rows_[static_cast<std::size_t>(node) * m_ + k]; }
  /// The bound on x from the velocity rows (f'² x <= v², the rows without a u term), at a
  /// node and at an interval's midpoint (docs/method.md §2.2, "Between the nodes"); +inf
  /// without velocity limits.
  double velocity_cap_node(int node) const { return vcap_nodes_[node]; }
  double velocity_cap_mid(int interval) const { return vcap_mids_[interval]; }
  /// The bounds on x at a node from its rows without a u term (a = 0, b != 0: the velocity
  /// rows, torque and acceleration rows at an exact zero-inertia point), d sqrt(x) dropped.
  double x_only_lo(int node) const { return xo_lo_[node]; }
  double x_only_hi(int node) const { return xo_hi_[node]; }
  /// Rows at rest (ṡ = 0) of the first / last node when its speed is zero, else empty.
  const std::vector<NodeRow>& rest_rows(bool end) const { return end ? rest_end_ : rest_start_; }
  double x_cap(int node) const { return x_cap_[node]; }
  /// Bound on an interval's control point from the external cap (+inf without one).
  double z_cap(int interval) const { return z_cap_[interval]; }
  /// Nodes given to the constructor, and nodes it added at zero-inertia points.
  int given_nodes() const { return given_nodes_; }
  int zero_inertia_nodes() const { return zero_inertia_nodes_; }
  double x_start() const { return x_start_; }
  double x_end() const { return x_end_; }
  bool has_viscous() const { return has_viscous_; }
  /// First non-finite row coefficient, as a message (empty if none).
  const std::string& bad_row() const { return bad_row_; }

 private:
  void evaluate_node(double s, NodeRow* out);
  std::vector<double> with_zero_inertia_points(const std::vector<double>& s);
  /// Where a new node between prev and next, nominally at c, goes: away from where a
  /// zero-inertia root's row loses its u coefficient at it (nodal_reachability.cpp).
  double clear_of_roots(double prev, double c, double next) const;
  /// Where a joint in constraints_.reversal_joints() reverses between two of the nodes s
  /// (f'_j changes sign), sorted.
  std::vector<double> reversal_points(const std::vector<double>& s) const;
  /// The reversals found between consecutive points of the scan s, inside (first, last).
  std::vector<double> reversal_roots(const std::vector<double>& s, double first, double last) const;
  /// Moves to the nodes s, evaluating only new points.
  void rebuild(const std::vector<double>& s);
  void update_caps();

  const PathConstraints& constraints_;
  std::vector<double> s_;
  int m_;
  double x_start_, x_end_;
  SpeedCap cap_;
  RowArray rows_;
  std::vector<double> vcap_nodes_, vcap_mids_, xo_lo_, xo_hi_;
  std::vector<NodeRow> rest_start_, rest_end_;
  std::vector<double> x_cap_, z_cap_;
  bool has_viscous_ = false;
  int given_nodes_ = 0, zero_inertia_nodes_ = 0;
  std::string bad_row_;
  // Velocity reversals of joints with Coulomb friction: nodes whose torque rows hold for both
  // signs of the friction (evaluate_node).
  std::vector<double> reversals_;
  // The zero-inertia roots that are nodes, sorted, each with its row's b / a' there.
  struct ZiRoot {
    double s, rho;
  };
  std::vector<ZiRoot> zi_roots_;
  std::vector<double> given_s_;
  std::vector<double> stops_;  // the stop nodes' s (set_stops)
  std::vector<double> stops_wanted_;  // the stops as given
  /// s with the stops in it: a node within the merge distance of a stop is its node.
  std::vector<double> with_stops(const std::vector<double>& s);
  bool clear_ = false;
  ConstraintRows scratch_;
  PathPoint point_;
};

struct NodalOutcome {
  SolveStatus status = SolveStatus::kNumericalError;
  std::string message;
  Profile profile;              ///< s, x, u, t and active (no torques) when optimal
  int linearisation_passes = 0; ///< passes of the viscous-friction linearisation (1 without)
  double node_violation = 0.0;  ///< largest normalised violation of the true rows at the nodes
};

/// Backward and forward passes on the grid. Rows with a d sqrt(x) term are linearised at the
/// previous pass's x (the first pass drops the term) until the nodal rows hold exactly.
NodalOutcome solve_on_grid(const Problem& problem, const NodalGrid& grid);

}  // namespace optrack::engine::internal

namespace optrack::engine::internal {

/// solve_on_grid, then the profile's own check (limit_check.hpp). Intervals whose dense check
/// exceeds a quarter of the sample tolerance are split (with their neighbours) and the grid
/// is solved again, a bounded number of times. Fills result: status (optimal only if the
/// nodes hold to 1e-9 and the dense check to 1e-3 of the limits), message, profile with the
/// torques, traverse time, limit_check and a detail line starting with `label`.
/// The refinement is bounded in rounds and in the nodes it adds (a round that would add more
/// than max(initial nodes, 50,000) in all is not made; the message says so).
/// reuse_rounds: a refinement re-solves and re-checks only what the split influences (the
/// same result to the bit; false recomputes everything, for the test that says so).
/// progress (may be empty) is called after every pass and check with the share of the rounds
/// done and the round; false ends the solve with the status cancelled.
void solve_and_check(const Problem& problem, NodalGrid& grid, const std::string& label,
                     SolveResult& result, bool reuse_rounds = true,
                     const ProgressFn& progress = {});

}  // namespace optrack::engine::internal
