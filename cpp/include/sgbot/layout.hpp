// Penalty cost of a 2-D table layout and its projected L-BFGS minimiser.
//
// The layout solver (python/sgbot/graph/solver/) places boxes on a table by minimising a sum of
// penalties over their centres P (n x 2, row-major, world metres on the table plane). Its Python
// version (NumPy: the cost in python/sgbot/graph/solver/terms.py, its twin here, and the optimiser in
// optimise.py there) builds the layouts of the dataset and stays the reference; the Python wrapper of
// this one is python/sgbot/native/layout.py (LayoutProblem). This native version of
// the same cost and optimiser serves the warm-started repair of imagined layouts, where the NumPy
// per-call overhead (~0.3 ms per cost evaluation for 8 boxes) dominated the imagination time.
//
// Every term acts on rows of P named by index; a "hard" term has weight `hard`, the soft (tidiness)
// terms are scaled by `soft`, the pull to the centre by `pull`, and an optional spring to `home`
// (the warm start) by `home_weight`. Terms, with v the violation:
//   order     v = s (P[a,k] - P[b,k]) + clear,         hard v^2 where v > 0   (a left of / behind b ...)
//   spacing   v = s (P[b,k] - P[a,k]) - space,         soft * space_w v^2     (same pairs as order)
//   align     v = P[a,k] - P[b,k] - offset,            soft * align_w v^2
//   close     v = |(P[a] - P[b], dz)| - limit,         hard v^2 where v > 0
//   symmetric v = the smaller-magnitude coordinate of P[a] - P[b] (ties: x), hard v^2
//   support   v = |P[a] - P[b]| - limit (per axis),    hard v^2 where v > 0, plus soft * centre_w |D|^2
//   overlap   penetration of footprints (gap_x - |dx|, gap_y - |dy|) when both > 0: hard v^2 along
//             the axis of least penetration
//   pull      pull |P[i] - centre|^2 for the listed nodes
//   home      home_weight |P[i] - home[i]|^2 for the variable nodes
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace sgbot::layout {

using Centres = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

/// The penalty terms of one layout problem. All indices are rows of P, 0 <= index < num_nodes.
struct Terms {
  std::int64_t num_nodes = 0;
  // order relations (and their soft spacing): axis k in {0, 1}, sign +-1
  std::vector<std::int64_t> order_a, order_b, order_axis;
  std::vector<double> order_sign, order_clear, order_space;
  // alignment of ordered neighbours on the other axis
  std::vector<std::int64_t> align_a, align_b, align_axis;
  std::vector<double> align_offset;
  // close-by: centre distance (with the fixed height difference dz) at most limit
  std::vector<std::int64_t> close_a, close_b;
  std::vector<double> close_limit, close_dz;
  // symmetrical-to: equal centres along the closer axis
  std::vector<std::int64_t> sym_a, sym_b;
  // supported objects stay over their support: |P[a] - P[b]| <= limit per axis
  std::vector<std::int64_t> support_a, support_b;
  std::vector<double> support_limit_x, support_limit_y;
  // footprints that must not overlap (half-extent sums plus the gap, per axis)
  std::vector<std::int64_t> pair_a, pair_b;
  std::vector<double> pair_gap_x, pair_gap_y;
  // nodes pulled towards the centre
  std::vector<std::int64_t> pull_nodes;
  double centre_x = 0.0, centre_y = 0.0;
};

struct Weights {
  double hard = 1000.0, space = 1.0, align = 1.0, centre = 1.0, home = 1.0;
};

/// Throws std::invalid_argument naming the term list when an index is out of range or the
/// per-term arrays of one term kind differ in length.
void check_terms(const Terms& terms);

/// The cost at P (num_nodes x 2) and, when `gradient` is not null, its gradient w.r.t. P (same
/// shape, overwritten). `home` (num_nodes x 2 or null) is the warm start; only the rows in
/// `variable` feel its spring.
double cost(const Terms& terms, const Weights& weights, double soft, double pull, const Centres& P,
            const Centres* home, const std::vector<std::int64_t>& variable, Centres* gradient);

struct MinimizeOptions {
  int max_iter = 200;     // L-BFGS iterations at most
  int memory = 8;         // correction pairs kept
  double max_step = 0.1;  // metres per coordinate per step at most
  double gtol = 1e-7;     // stop when the projected gradient is below this (max norm)
  double ftol = 1e-10;    // relative decrease counted as a stall (3 in a row stop)
};

struct MinimizeResult {
  Centres P;  // the final centres (fixed rows unchanged)
  double cost = 0.0;
  int iterations = 0;
  int evaluations = 0;
};

/// Minimises the cost over the rows `variable` of P within lo <= P <= hi (both num_nodes x 2; only
/// the variable rows are read), the other rows fixed at P0: projected L-BFGS with a backtracking
/// Armijo line search (at most 20 halvings), the same algorithm as the Python reference.
MinimizeResult minimize(const Terms& terms, const Weights& weights, double soft, double pull,
                        const Centres& P0, const Centres* home, const std::vector<std::int64_t>& variable,
                        const Centres& lo, const Centres& hi, const MinimizeOptions& options);

}  // namespace sgbot::layout
