// Micro-benchmarks of the sgbot kernels on deterministic synthetic data.
#include "fixtures.hpp"

#include "sgbot/backproject.hpp"
#include "sgbot/bucket_grid.hpp"
#include "sgbot/collision.hpp"
#include "sgbot/filters.hpp"
#include "sgbot/kdtree.hpp"
#include "sgbot/match.hpp"
#include "sgbot/occupancy.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

namespace sgbot::bench {
namespace {

// Exact bounded nearest neighbour in the bucket grid, hinted by the true neighbour of a nearby point
// (the situation of a converging ICP iteration).
void BM_BucketGridNearestHinted(benchmark::State& state) {
  const Points3 Q = blob_surface(2048, 1);
  const Points3 P = partial_view(Q, Transform::Identity(), 0.001, 1000, 2);
  const BucketGrid<3> grid(Q.data(), Q.rows(), 3);
  std::vector<std::int32_t> hint(static_cast<std::size_t>(P.rows()));
  for (Index i = 0; i < P.rows(); ++i)
    hint[static_cast<std::size_t>(i)] = grid.nearest_slot(P.row(i).transpose(), 4e-4).index;
  for (auto _ : state)
    for (Index i = 0; i < P.rows(); ++i)
      benchmark::DoNotOptimize(
          grid.nearest_slot(P.row(i).transpose(), 4e-4, hint[static_cast<std::size_t>(i)]));
  state.SetItemsProcessed(state.iterations() * P.rows());
}
BENCHMARK(BM_BucketGridNearestHinted);

void BM_BucketGridNearestBounded(benchmark::State& state) {
  const Points3 Q = blob_surface(2048, 1);
  const Points3 P = partial_view(Q, Transform::Identity(), 0.001, 1000, 2);
  const BucketGrid<3> grid(Q.data(), Q.rows(), 3);
  for (auto _ : state)
    for (Index i = 0; i < P.rows(); ++i)
      benchmark::DoNotOptimize(grid.nearest_slot(P.row(i).transpose(), 4e-4));
  state.SetItemsProcessed(state.iterations() * P.rows());
}
BENCHMARK(BM_BucketGridNearestBounded);

void BM_KDTreeNearest(benchmark::State& state) {
  const Points3 Q = blob_surface(2048, 1);
  const Points3 P = partial_view(Q, Transform::Identity(), 0.001, 1000, 2);
  const KDTree tree(view_points(Q.data(), Q.rows()));
  std::vector<double> d;
  std::vector<Index> idx;
  for (auto _ : state) tree.query(view_points(P.data(), P.rows()), 1, INFINITY, 1, d, idx);
  state.SetItemsProcessed(state.iterations() * P.rows());
}
BENCHMARK(BM_KDTreeNearest);

void BM_Match(benchmark::State& state) {
  const Points3 Q = blob_surface(2048, 1);
  const Transform T = random_pose(3, M_PI, 0.1);
  const Points3 P = partial_view(Q, T.inverse(), 0.001, 1000, 2);
  MatchOptions o;
  o.num_threads = static_cast<int>(state.range(1));
  const auto seeds = state.range(0) == 0 ? euler_grid_rotations({-M_PI, -M_PI / 2, 0, M_PI / 2, M_PI})
                                         : yaw_rotations(20, false);
  for (auto _ : state)
    benchmark::DoNotOptimize(
        match(view_points(P.data(), P.rows()), view_points(Q.data(), Q.rows()), seeds, o));
}
BENCHMARK(BM_Match)
    ->ArgNames({"preset", "threads"})
    ->Args({0, 1})
    ->Args({0, 2})
    ->Args({1, 1})
    ->Unit(benchmark::kMillisecond);

void BM_VoxelDownsample(benchmark::State& state) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Points3 P(state.range(0), 3);
  for (Index i = 0; i < P.rows(); ++i) P.row(i) << u(rng), u(rng), u(rng);
  for (auto _ : state) benchmark::DoNotOptimize(voxel_downsample(view_points(P.data(), P.rows()), 0.01));
  state.SetItemsProcessed(state.iterations() * P.rows());
}
BENCHMARK(BM_VoxelDownsample)->Arg(307200)->Unit(benchmark::kMillisecond);

void BM_Backproject(benchmark::State& state) {
  const int H = 480, W = 640;
  std::vector<float> depth(static_cast<std::size_t>(H * W));
  std::vector<std::int32_t> labels(depth.size());
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      depth[static_cast<std::size_t>(v * W + u)] = 0.5f + 0.001f * static_cast<float>((u * 7 + v * 3) % 500);
      labels[static_cast<std::size_t>(v * W + u)] = (u / 80) + 8 * (v / 120) - 3;  // some background
    }
  Eigen::Matrix3d K;
  K << 415.69, 0, 319.5, 0, 415.69, 239.5, 0, 0, 1;
  BackprojectOptions o;
  o.erode_pixels = static_cast<int>(state.range(0));
  DepthView view{depth.data(), nullptr, H, W};
  for (auto _ : state) benchmark::DoNotOptimize(backproject_instances(view, labels.data(), K, o));
}
BENCHMARK(BM_Backproject)->ArgName("erode")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_OccupancyStep(benchmark::State& state) {
  // 2,048 goal points against 8 objects' clouds, sigma = 1 cm, projected (one step of the loop).
  std::vector<Points3> clouds;
  std::vector<PointsView> views;
  for (int j = 0; j < 8; ++j) {
    Points3 c = blob_surface(1000, 10 + static_cast<std::uint32_t>(j));
    c.col(0).array() += 0.2 * (j % 4) - 0.3;
    c.col(1).array() += 0.25 * (j / 4) - 0.1;
    clouds.push_back(std::move(c));
  }
  for (const auto& c : clouds) views.emplace_back(c.data(), c.rows(), 3);
  const Points3 goal = blob_surface(2048, 5);
  const std::vector<PointsView> goals{view_points(goal.data(), goal.rows())};
  for (auto _ : state) {
    const OccupancyIndex index(views, true, 0.01);
    benchmark::DoNotOptimize(index.distance_matrix(goals, {}, 1));
  }
}
BENCHMARK(BM_OccupancyStep)->Unit(benchmark::kMicrosecond);

void BM_ConvexHullCollide(benchmark::State& state) {
  const Points3 a = blob_surface(500, 6);
  const ConvexHull hull(view_points(a.data(), a.rows()));
  Transform Tb = Transform::Identity();
  Tb(0, 3) = state.range(0) == 0 ? 0.1 : 0.3;  // overlapping or apart
  for (auto _ : state) benchmark::DoNotOptimize(hull.collide(Transform::Identity(), hull, Tb));
}
BENCHMARK(BM_ConvexHullCollide)->ArgName("apart")->Arg(0)->Arg(1);

// (5,000 -> 1,024: a model input; 1,000 -> 100: match's coarse sample, a serial step of every match.)
void BM_FarthestPointSampling(benchmark::State& state) {
  const Points3 P = blob_surface(state.range(0), 7);
  for (auto _ : state)
    benchmark::DoNotOptimize(farthest_point_sampling(view_points(P.data(), P.rows()), state.range(1)));
}
BENCHMARK(BM_FarthestPointSampling)
    ->ArgNames({"points", "count"})
    ->Args({5000, 1024})
    ->Args({1000, 100})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace sgbot::bench
