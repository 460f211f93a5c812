#include "sgbot/match.hpp"

#include "sgbot/bucket_grid.hpp"
#include "sgbot/filters.hpp"
#include "sgbot/parallel.hpp"

#include <Eigen/SVD>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <ctime>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <numeric>
#include <stdexcept>
#include <string>
#include <thread>

namespace sgbot {

std::vector<Eigen::Matrix3d> euler_grid_rotations(const std::vector<double>& values) {
  std::vector<Eigen::Matrix3d> out;
  out.reserve(values.size() * values.size() * values.size());
  for (double a : values)
    for (double b : values)
      for (double c : values)
        out.push_back(
            (Eigen::AngleAxisd(c, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(b, Eigen::Vector3d::UnitY()) *
             Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()))
                .toRotationMatrix());
  return out;
}

std::vector<Eigen::Matrix3d> yaw_rotations(int count, bool flip) {
  if (count < 1) throw std::invalid_argument("yaw seed count must be >= 1");
  std::vector<Eigen::Matrix3d> out;
  const Eigen::Matrix3d half_turn_x = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (int f = 0; f < (flip ? 2 : 1); ++f)
    for (int k = 0; k < count; ++k) {
      const Eigen::Matrix3d yaw =
          Eigen::AngleAxisd(2.0 * M_PI * k / count, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      out.push_back(f == 0 ? yaw : Eigen::Matrix3d(yaw * half_turn_x));
    }
  return out;
}

std::vector<int> distinct_rotations(const std::vector<Eigen::Matrix3d>& rotations, double tol) {
  std::vector<int> keep;
  for (int i = 0; i < static_cast<int>(rotations.size()); ++i) {
    bool seen = false;
    for (int j : keep)
      if ((rotations[static_cast<std::size_t>(i)] - rotations[static_cast<std::size_t>(j)]).norm() <= tol) {
        seen = true;
        break;
      }
    if (!seen) keep.push_back(i);
  }
  return keep;
}

void check_match_options(const MatchOptions& o) {
  auto fail = [](const std::string& m) { throw std::invalid_argument(m); };
  if (!(o.max_correspondence_distance > 0.0) || !std::isfinite(o.max_correspondence_distance))
    fail("max_correspondence_distance must be a positive finite distance in metres");
  if (o.max_iterations < 1) fail("max_iterations must be >= 1");
  if (!(o.translation_tolerance >= 0.0) || !(o.rotation_tolerance >= 0.0))
    fail("translation_tolerance and rotation_tolerance must be >= 0");
  if (o.coarse_iterations < 0) fail("coarse_iterations must be >= 0");
  if (!(o.relative_score_tolerance >= 0.0)) fail("relative_score_tolerance must be >= 0");
  if (!(o.coarse_distance_factor >= 1.0) || !std::isfinite(o.coarse_distance_factor))
    fail("coarse_distance_factor must be a finite number >= 1");
  if (o.num_threads < 0) fail("num_threads must be >= 0 (0 = all hardware threads)");
}

namespace {

// Approximate nearest neighbours for the early iterations: a grid over Q's box (grown by d_max) whose
// cells remember the point of Q nearest to their centre. A lookup is one load and one distance, within
// 2 * half-diagonal of the true neighbour. Cells are filled lazily -- an exact bounded search from the
// centre, the first time a query lands there -- because ICP only ever visits a small band of cells, and
// the fill is shared by all seeds. Racing threads compute the same value, so relaxed atomics suffice
// and the result does not depend on the thread count.
class NearestCellCache {
 public:
  NearestCellCache(const BucketGrid<3>& grid, double d_max) : grid_(grid), d_max_(d_max) {
    const Eigen::Vector3d lo = grid.lower().array() - d_max, hi = grid.upper().array() + d_max;
    const Eigen::Vector3d extent = hi - lo;
    double cell = d_max / 4.0;
    const std::int64_t budget = std::int64_t{1} << 18;
    for (;;) {
      std::int64_t cells = 1;
      for (int d = 0; d < 3; ++d) {
        dims_[d] = static_cast<std::int64_t>(std::ceil(extent[d] / cell));
        cells *= dims_[d];
      }
      if (cells <= budget) break;
      cell *= 1.2;
    }
    lo_ = lo;
    inv_cell_ = 1.0 / cell;
    cell_ = cell;
    const double half_diagonal = 0.5 * std::sqrt(3.0) * cell;
    fill_bound_sq_ = (d_max + half_diagonal) * (d_max + half_diagonal);
    const std::int64_t cells = dims_[0] * dims_[1] * dims_[2];
    slots_ = std::make_unique<std::atomic<std::int32_t>[]>(static_cast<std::size_t>(cells));
    for (std::int64_t c = 0; c < cells; ++c)
      slots_[static_cast<std::size_t>(c)].store(kUnknown, std::memory_order_relaxed);
  }

  // Grid slot of an approximate neighbour of x, or -1 when Q is surely farther than d_max.
  std::int32_t lookup(const Eigen::Vector3d& x) const {
    std::int64_t c[3];
    for (int d = 0; d < 3; ++d) {
      const double g = std::floor((x[d] - lo_[d]) * inv_cell_);
      if (!(g >= 0.0) || g >= static_cast<double>(dims_[d])) return -1;  // outside Q's box grown by d_max
      c[d] = static_cast<std::int64_t>(g);
    }
    const std::size_t index = static_cast<std::size_t>(c[0] + dims_[0] * (c[1] + dims_[1] * c[2]));
    const std::int32_t slot = slots_[index].load(std::memory_order_relaxed);
    return slot == kUnknown ? fill(index, c) : slot;
  }

  // The exact nearest point to the centre of cell c (bounded by d_max + half-diagonal), stored.
  std::int32_t fill(std::size_t index, const std::int64_t c[3]) const {
    const Eigen::Vector3d centre = lo_ + (Eigen::Vector3d(c[0], c[1], c[2]).array() + 0.5).matrix() * cell_;
    // A filled neighbour's answer is at most one cell farther than this cell's: a tight bound that
    // keeps the exact search small. The answer is the same with or without it.
    std::int32_t hint = -1;
    double hint_d2 = fill_bound_sq_;
    const std::int64_t step[3] = {1, dims_[0], dims_[0] * dims_[1]};
    for (int d = 0; d < 3; ++d)
      for (const int side : {-1, 1}) {
        if (c[d] + side < 0 || c[d] + side >= dims_[d]) continue;
        const std::int32_t s =
            slots_[static_cast<std::size_t>(static_cast<std::int64_t>(index) + side * step[d])].load(
                std::memory_order_relaxed);
        if (s < 0) continue;
        const double d2 = (grid_.slot_point(s) - centre).squaredNorm();
        if (d2 < hint_d2 || (d2 == hint_d2 && s < hint)) {
          hint_d2 = d2;
          hint = s;
        }
      }
    const std::int32_t slot = grid_.nearest_slot(centre, fill_bound_sq_, hint).index;
    slots_[index].store(slot, std::memory_order_relaxed);
    return slot;
  }

 private:
  static constexpr std::int32_t kUnknown = -2;
  const BucketGrid<3>& grid_;
  double d_max_;
  Eigen::Vector3d lo_;
  double cell_ = 1.0, inv_cell_ = 1.0, fill_bound_sq_ = 0.0;
  std::int64_t dims_[3] = {0, 0, 0};
  std::unique_ptr<std::atomic<std::int32_t>[]> slots_;
};

// Sums of one correspondence pass: what the closed-form (Kabsch) solve and the convergence test need.
struct Sums {
  Eigen::Vector3d p = Eigen::Vector3d::Zero(), q = Eigen::Vector3d::Zero();
  Eigen::Matrix3d pq = Eigen::Matrix3d::Zero();
  double d2 = 0.0;
  Index pairs = 0;
  bool changed = false;

  Sums& operator+=(const Sums& o) {
    p += o.p;
    q += o.q;
    pq += o.pq;
    d2 += o.d2;
    pairs += o.pairs;
    changed |= o.changed;
    return *this;
  }
};

// Points per chunk of one correspondence pass: the unit of work threads share within an ICP
// iteration. Chunk sums are added in chunk order, so a pass gives the same sums whoever computed
// which chunk, on any number of threads.
constexpr Index kChunkPoints = 64;

// Share of the coarse stage's wall time its workers must have spent on the CPU for the refinement to
// share passes between threads (idle machine: ~0.95 or more; the other core busy: ~0.5-0.75).
constexpr double kFreeCoreShare = 0.85;

// CPU time of the calling thread, seconds.
double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The refinement's workers. Each refines whole seeds while there are seeds left; a worker with none
// left then helps the seeds still running, chunk by chunk of their passes. Without it the slowest
// of the 3 refined seeds (often half of the refinement's work) set the wall time on 2 threads. The
// owner of a pass publishes it only while a helper is idle (otherwise a pass costs one atomic load
// more), computes chunks itself too, and waits only for chunks a helper has claimed. A waiting
// thread yields for at most kSpin (the next pass of the tail comes within ~0.1 ms, and waking a
// blocked thread costs tens of microseconds on a VM), then blocks: never a long spin, since the
// other core may be busy with other work.
class Team {
 public:
  // `sharing`: whether passes are offered at all (the caller turns it off when its threads did not
  // get their cores to themselves in the coarse stage).
  Team(std::size_t seeds, bool sharing) : unfinished_(seeds), sharing_(sharing) {}

  // Runs fn(0) ... fn(chunks - 1), sharing them with idle helpers; returns when all are done. The
  // chunks left are offered as soon as a helper is idle, also in the middle of the pass: a worker
  // that ran out of seeds would otherwise wait for the next pass (one pass, ~0.2 ms, is as long as
  // the whole tail of some seeds).
  void share(int chunks, const std::function<void(int)>& fn) {
    Job job;
    job.fn = &fn;
    job.chunks = chunks;
    bool published = false;
    const bool offer = chunks > 1 && sharing_.load(std::memory_order_acquire);
    for (int j = job.next.fetch_add(1); j < chunks; j = job.next.fetch_add(1)) {
      if (offer && !published && j + 1 < chunks && idle_.load(std::memory_order_acquire) > 0) {
        std::lock_guard<std::mutex> lock(mutex_);
        open_.push_back(&job);
        published_.fetch_add(1, std::memory_order_acq_rel);
        published = true;
        work_.notify_all();
      }
      fn(j);
      job.done.fetch_add(1, std::memory_order_acq_rel);
    }
    if (!published) return;
    auto all_done = [&] {
      return job.done.load(std::memory_order_acquire) == chunks &&
             job.helpers.load(std::memory_order_acquire) == 0;
    };
    briefly_wait_for(all_done);
    std::unique_lock<std::mutex> lock(mutex_);
    open_.erase(
        std::find(open_.begin(), open_.end(), &job));  // every chunk is claimed: nothing left to offer
    finished_.wait(lock, all_done);
  }

  // A seed's refinement ended (helpers stop when none is left).
  void seed_finished() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (unfinished_.fetch_sub(1, std::memory_order_acq_rel) == 1) work_.notify_all();
  }

  // Helps the passes of other workers until every seed is finished.
  void help() {
    std::unique_lock<std::mutex> lock(mutex_);
    idle_.fetch_add(1, std::memory_order_acq_rel);
    for (;;) {
      Job* job = nullptr;
      for (Job* candidate : open_)
        if (candidate->next.load(std::memory_order_relaxed) < candidate->chunks) job = candidate;
      if (job) {
        job->helpers.fetch_add(1, std::memory_order_acq_rel);
        lock.unlock();
        const double cpu0 = thread_cpu_seconds();
        const auto wall0 = std::chrono::steady_clock::now();
        for (int j = job->next.fetch_add(1); j < job->chunks; j = job->next.fetch_add(1)) {
          (*job->fn)(j);
          job->done.fetch_add(1, std::memory_order_acq_rel);
        }
        // Descheduled while holding a chunk (the owner waited for it): another process wants
        // this core, so stop offering passes for the rest of this match.
        const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
        if (wall - (thread_cpu_seconds() - cpu0) > kPreempted)
          sharing_.store(false, std::memory_order_release);
        lock.lock();
        job->helpers.fetch_sub(1, std::memory_order_acq_rel);
        finished_.notify_all();
        continue;
      }
      const std::uint64_t seen = published_.load(std::memory_order_acquire);
      auto news = [&] {
        return published_.load(std::memory_order_acquire) != seen ||
               unfinished_.load(std::memory_order_acquire) == 0;
      };
      lock.unlock();
      briefly_wait_for(news);
      lock.lock();
      if (unfinished_.load(std::memory_order_acquire) == 0) break;
      work_.wait(lock, news);
    }
    idle_.fetch_sub(1, std::memory_order_acq_rel);
  }

 private:
  static constexpr std::chrono::microseconds kSpin{50};
  static constexpr double kPreempted = 200e-6;  // seconds of wall time not spent on the CPU

  template <class Predicate>
  static void briefly_wait_for(Predicate ready) {
    const auto until = std::chrono::steady_clock::now() + kSpin;
    while (!ready() && std::chrono::steady_clock::now() < until) std::this_thread::yield();
  }

  struct Job {
    const std::function<void(int)>* fn = nullptr;
    int chunks = 0;
    std::atomic<int> next{0}, done{0}, helpers{0};
  };
  std::mutex mutex_;
  std::condition_variable work_, finished_;
  std::vector<Job*> open_;
  std::atomic<std::size_t> unfinished_;
  std::atomic<std::uint64_t> published_{0};
  std::atomic<int> idle_{0};
  std::atomic<bool> sharing_;
};

// Pose and per-point correspondence hints of one ICP run.
struct IcpState {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  std::vector<std::int32_t> hint;  // per source point: grid slot of its last correspondence, -1 if none
  std::vector<Sums> chunk_sums;    // scratch of one pass, per chunk of points
  int iterations = 0;
  bool converged = false;
};

struct Evaluation {
  double score = 0.0, residual = 0.0, inlier_fraction = 0.0;
};

enum class Search { kCoarse, kApproximate, kExact };

// Approximate correspondences are piecewise constant and can flip between two sets forever, so their
// stage stops at a looser tolerance or this cap; the exact stage then converges properly.
constexpr int kApproximateIterations = 30;

constexpr double kApproximateTranslationTolerance = 1e-4;  // metres
constexpr double kApproximateRotationTolerance = 1e-3;     // radians

class Aligner {
 public:
  Aligner(const BucketGrid<3>& grid, const NearestCellCache& cache, const MatchOptions& o)
      : grid_(grid),
        cache_(cache),
        o_(o),
        d2_max_(o.max_correspondence_distance * o.max_correspondence_distance),
        d2_coarse_(d2_max_ * o.coarse_distance_factor * o.coarse_distance_factor) {}

  // Correspondence of x: exact (bounded by the hint, the cell's candidate and d_max) or approximate.
  BucketGrid<3>::Hit correspondence(const Eigen::Vector3d& x, std::int32_t hint, Search search) const {
    if (search != Search::kExact) {
      BucketGrid<3>::Hit hit;
      const std::int32_t candidate = cache_.lookup(x);
      if (candidate >= 0) {
        const double d2 = (grid_.slot_point(candidate) - x).squaredNorm();
        if (d2 < (search == Search::kCoarse ? d2_coarse_ : d2_max_)) hit = {candidate, d2};
      }
      return hit;
    }
    // Exact: the last correspondence usually bounds the search tightly; without one, the cell's
    // candidate does (and a cell with none proves that Q is farther than d_max).
    // (nearest_slot measures the hint itself and never loses it.)
    if (hint >= 0 && (grid_.slot_point(hint) - x).squaredNorm() < d2_max_)
      return grid_.nearest_slot(x, d2_max_, hint);
    const std::int32_t candidate = cache_.lookup(x);
    if (candidate < 0) return {};
    return grid_.nearest_slot(x, d2_max_, candidate);
  }

  // Point-to-point ICP of the rows of `source` for up to `iterations` steps; `team` (or null) shares
  // the passes with idle workers.
  void run(IcpState& s, const Points3& source, int iterations, Search search, Team* team = nullptr) const {
    const Index n = source.rows();
    if (static_cast<Index>(s.hint.size()) != n) s.hint.assign(static_cast<std::size_t>(n), -1);
    const int chunks = static_cast<int>((n + kChunkPoints - 1) / kChunkPoints);
    s.chunk_sums.resize(static_cast<std::size_t>(chunks));
    // One chunk of a pass: its points' correspondences (hints updated) and their sums.
    // (Locals, not captured references: the hint stores could alias them and force reloads.)
    const std::function<void(int)> chunk = [this, &s, &source, n, search](int j) {
      Sums part;
      const Eigen::Matrix3d R = s.R;
      const Eigen::Vector3d t = s.t;
      std::int32_t* const hint = s.hint.data();
      const Index end = std::min(n, (j + 1) * kChunkPoints);
      for (Index i = j * kChunkPoints; i < end; ++i) {
        const Eigen::Vector3d p = source.row(i).transpose();
        const auto hit = correspondence(R * p + t, hint[i], search);
        part.changed |= hint[i] != hit.index;
        hint[i] = hit.index;
        if (hit.index < 0) continue;
        const Eigen::Vector3d q = grid_.slot_point(hit.index);
        part.d2 += hit.distance_sq;
        part.p += p;
        part.q += q;
        part.pq.noalias() += p * q.transpose();
        ++part.pairs;
      }
      s.chunk_sums[static_cast<std::size_t>(j)] = part;
    };
    s.converged = false;
    double previous_score = 0.0;
    for (int it = 0; it < iterations; ++it) {
      // One pass: every point's correspondence, and the sums the closed-form solve needs.
      if (team) {
        team->share(chunks, chunk);
      } else {
        for (int j = 0; j < chunks; ++j) chunk(j);
      }
      Sums total;
      total.changed = it == 0;
      for (const Sums& part : s.chunk_sums) total += part;
      const Index pairs = total.pairs;
      ++s.iterations;
      if (pairs < 3) return;  // nothing left to pull on: keep the pose, not converged
      // Converged when the correspondences repeat (the solve would return the same pose) or the
      // truncated score stalls: along a symmetry (a bowl's axis) ICP slides forever without gain.
      const double cap = search == Search::kCoarse ? d2_coarse_ : d2_max_;
      const double score = (total.d2 + static_cast<double>(n - pairs) * cap) / static_cast<double>(n);
      const bool stalled = it > 0 && previous_score - score <= o_.relative_score_tolerance * previous_score;
      previous_score = score;
      if (!total.changed || (search == Search::kExact && stalled)) {
        s.converged = true;
        return;
      }
      const double inv = 1.0 / static_cast<double>(pairs);
      const Eigen::Vector3d mp = total.p * inv, mq = total.q * inv;
      const Eigen::Matrix3d H = total.pq * inv - mp * mq.transpose();
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
      D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
      const Eigen::Matrix3d R_new = svd.matrixV() * D * svd.matrixU().transpose();
      const Eigen::Vector3d t_new = mq - R_new * mp;
      const double turn = Eigen::AngleAxisd(R_new * s.R.transpose()).angle();
      const double shift = (t_new - s.t).norm();
      s.R = R_new;
      s.t = t_new;
      const bool exact = search == Search::kExact;
      if (shift <= (exact ? o_.translation_tolerance : kApproximateTranslationTolerance) &&
          turn <= (exact ? o_.rotation_tolerance : kApproximateRotationTolerance)) {
        s.converged = true;
        return;
      }
    }
  }

  // Score, residual and inlier share of the pose in `s`. The correspondences are found chunk by
  // chunk (shared with idle workers through `team`, or null), and the sums taken in point order
  // afterwards, so the result is the same on any number of threads.
  Evaluation evaluate(const IcpState& s, const Points3& source, Search search, Team* team = nullptr) const {
    const Index n = source.rows();
    const bool hinted = static_cast<Index>(s.hint.size()) == n;
    std::vector<double> pair_d2(static_cast<std::size_t>(n));  // -1: no correspondence
    const std::function<void(int)> chunk = [this, &s, &source, &pair_d2, n, hinted, search](int j) {
      const Index end = std::min(n, (j + 1) * kChunkPoints);
      for (Index i = j * kChunkPoints; i < end; ++i) {
        const std::size_t k = static_cast<std::size_t>(i);
        const Eigen::Vector3d p = source.row(i).transpose();
        const auto hit = correspondence(s.R * p + s.t, hinted ? s.hint[k] : -1, search);
        pair_d2[k] = hit.index >= 0 ? hit.distance_sq : -1.0;
      }
    };
    const int chunks = static_cast<int>((n + kChunkPoints - 1) / kChunkPoints);
    if (team) {
      team->share(chunks, chunk);
    } else {
      for (int j = 0; j < chunks; ++j) chunk(j);
    }
    double inlier_sum = 0.0;
    Index inliers = 0;
    for (const double d2 : pair_d2)
      if (d2 >= 0.0) {
        inlier_sum += d2;
        ++inliers;
      }
    Evaluation e;
    const double cap = search == Search::kCoarse ? d2_coarse_ : d2_max_;
    e.score = (inlier_sum + static_cast<double>(n - inliers) * cap) / static_cast<double>(n);
    e.residual = inliers > 0 ? inlier_sum / static_cast<double>(inliers) : 0.0;
    e.inlier_fraction = static_cast<double>(inliers) / static_cast<double>(n);
    return e;
  }

 private:
  const BucketGrid<3>& grid_;
  const NearestCellCache& cache_;
  const MatchOptions& o_;
  double d2_max_, d2_coarse_;
};

struct Candidate {
  int seed = -1;
  IcpState state;
  Evaluation eval;
};

bool better(const Candidate& a, const Candidate& b) {
  if (a.eval.score != b.eval.score) return a.eval.score < b.eval.score;
  return a.seed < b.seed;  // deterministic tie-break
}

MatchResult match_impl(const PointsView& P_in, const PointsView& Q_in,
                       const std::vector<Eigen::Matrix3d>& seeds, const MatchOptions& o, int num_threads) {
  if (P_in.rows() == 0)
    throw std::invalid_argument("P must hold at least one point, got an empty (0, 3) array");
  if (Q_in.rows() == 0)
    throw std::invalid_argument("Q must hold at least one point, got an empty (0, 3) array");
  if (Q_in.rows() > (Index{1} << 30)) throw std::invalid_argument("Q must hold fewer than 2^30 points");
  if (seeds.empty()) throw std::invalid_argument("seeds must hold at least one rotation");
  require_finite(P_in, "P");
  require_finite(Q_in, "Q");
  check_match_options(o);

  // Work in centred coordinates: better conditioned, and seeds rotate about the centroids.
  const Eigen::RowVector3d cP = P_in.colwise().mean();
  // Without centroid alignment both clouds are centred on P's centroid, so an identity seed is the
  // identity transform.
  const Eigen::RowVector3d cQ = o.align_centroids ? Eigen::RowVector3d(Q_in.colwise().mean()) : cP;
  const Points3 P = P_in.rowwise() - cP;
  const Points3 Q = Q_in.rowwise() - cQ;
  const BucketGrid<3> grid(Q.data(), Q.rows(), 3);

  const std::vector<int> distinct = distinct_rotations(seeds);
  std::vector<Candidate> candidates(distinct.size());
  for (std::size_t c = 0; c < distinct.size(); ++c) {
    candidates[c].seed = distinct[c];
    candidates[c].state.R = seeds[static_cast<std::size_t>(distinct[c])];
  }

  // One nearest-cell cache for all seeds and threads. Its cells are written as they are first visited,
  // almost all of them by the coarse stage (on the benchmark's cases ~670 cells per match, ~1.1 ms of
  // the coarse stage's ~6 ms on one thread; the refinement adds a handful). With a cache per worker,
  // each of 2 workers filled ~85 % of those cells again. A cell's value does not depend on who fills
  // it, so results do not depend on the thread count. The cache serves the coarse stage's wider
  // pairing distance too.
  const double cache_distance = o.max_correspondence_distance * std::max(1.0, o.coarse_distance_factor);
  const NearestCellCache cache(grid, cache_distance);
  const Aligner aligner(grid, cache, o);

  // Coarse stage: approximate correspondences on farthest-point samples of P; keep the best few.
  bool cores_free = true;
  const bool coarse = o.coarse_iterations > 0 && o.refine_top > 0 &&
                      static_cast<std::size_t>(o.refine_top) < candidates.size();
  if (coarse) {
    Points3 sample;
    if (o.coarse_points > 0 && o.coarse_points < P.rows()) {
      const std::vector<Index> pick =
          farthest_point_sampling(view_points(P.data(), P.rows()), o.coarse_points, 0);
      sample.resize(static_cast<Index>(pick.size()), 3);
      for (std::size_t k = 0; k < pick.size(); ++k) sample.row(static_cast<Index>(k)) = P.row(pick[k]);
    } else {
      sample = P;
    }
    const std::size_t workers = worker_count(candidates.size(), num_threads);
    std::vector<double> cpu(workers, 0.0), wall(workers, 0.0);
    parallel_for_workers(candidates.size(), num_threads, [&](std::size_t c, std::size_t worker) {
      const double cpu0 = workers > 1 ? thread_cpu_seconds() : 0.0;
      const auto wall0 = std::chrono::steady_clock::now();
      aligner.run(candidates[c].state, sample, o.coarse_iterations, Search::kCoarse);
      candidates[c].eval = aligner.evaluate(candidates[c].state, sample, Search::kCoarse);
      if (workers > 1) {
        cpu[worker] += thread_cpu_seconds() - cpu0;
        wall[worker] += std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
      }
    });
    // Did the workers have their cores to themselves? (Under load they run ~half the time.)
    const double cpu_sum = std::accumulate(cpu.begin(), cpu.end(), 0.0);
    const double wall_sum = std::accumulate(wall.begin(), wall.end(), 0.0);
    cores_free = wall_sum <= 0.0 || cpu_sum >= kFreeCoreShare * wall_sum;
    std::sort(candidates.begin(), candidates.end(), better);
    candidates.resize(static_cast<std::size_t>(o.refine_top));
    for (auto& c : candidates) c.state.hint.clear();  // hints were per sample point
  }

  // Refinement on all of P: approximate correspondences until they settle, then exact ones. Seeds
  // run on the workers in parallel; a worker with no seed left helps the others (see Team).
  {
    const std::size_t workers = worker_count(candidates.size(), num_threads);
    // Sharing passes pays only while the helpers have a core each: a helper descheduled while it
    // holds a chunk stalls the owner (with the other core busy, 2 threads took 31 ms per match
    // against 27 ms on 1). Results are the same either way.
    Team team(candidates.size(), cores_free);
    Team* shared = workers > 1 ? &team : nullptr;
    std::exception_ptr error;
    std::mutex error_mutex;
    parallel_for_workers(
        candidates.size(), num_threads,
        [&](std::size_t c, std::size_t) {
          // Every seed must reach seed_finished (the helpers wait for all of them), so errors are
          // kept here rather than stopping the loop.
          try {
            IcpState& s = candidates[c].state;
            aligner.run(s, P, std::min(o.max_iterations, kApproximateIterations), Search::kApproximate,
                        shared);
            aligner.run(s, P, o.max_iterations, Search::kExact, shared);
            candidates[c].eval = aligner.evaluate(s, P, Search::kExact, shared);
          } catch (...) {
            std::lock_guard<std::mutex> lock(error_mutex);
            if (!error) error = std::current_exception();
          }
          team.seed_finished();
        },
        [&](std::size_t) {
          if (shared) team.help();
        });
    if (error) std::rethrow_exception(error);
  }
  const Candidate& best = *std::min_element(candidates.begin(), candidates.end(), better);

  MatchResult r;
  // Undo the centring: q = R (p - cP) + t + cQ.
  r.T.topLeftCorner<3, 3>() = best.state.R;
  r.T.topRightCorner<3, 1>() = best.state.t + cQ.transpose() - best.state.R * cP.transpose();
  r.score = best.eval.score;
  r.residual = best.eval.residual;
  r.inlier_fraction = best.eval.inlier_fraction;
  r.seed_index = best.seed;
  r.iterations = best.state.iterations;
  r.converged = best.state.converged;
  r.seeds_tried = static_cast<int>(distinct.size());
  return r;
}

}  // namespace

MatchResult match(const PointsView& P, const PointsView& Q, const std::vector<Eigen::Matrix3d>& seeds,
                  const MatchOptions& options) {
  return match_impl(P, Q, seeds, options, options.num_threads);
}

std::vector<MatchResult> match_batch(const std::vector<PointsView>& Ps, const std::vector<PointsView>& Qs,
                                     const std::vector<Eigen::Matrix3d>& seeds, const MatchOptions& options) {
  if (Ps.size() != Qs.size())
    throw std::invalid_argument("Ps and Qs must have the same length, got " + std::to_string(Ps.size()) +
                                " and " + std::to_string(Qs.size()));
  check_match_options(options);
  std::vector<MatchResult> out(Ps.size());
  parallel_for(Ps.size(), options.num_threads, [&](std::size_t i) {
    try {
      out[i] = match_impl(Ps[i], Qs[i], seeds, options, 1);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("pair " + std::to_string(i) + ": " + e.what());
    }
  });
  return out;
}

}  // namespace sgbot
