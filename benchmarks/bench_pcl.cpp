// PCL's IterativeClosestPoint on the same synthetic data, one seed (the reference implementation).
#include "fixtures.hpp"

#include <benchmark/benchmark.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

namespace sgbot::bench {
namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr to_pcl(const Points3& p) {
  auto cloud = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (Index i = 0; i < p.rows(); ++i)
    cloud->push_back(
        pcl::PointXYZ(static_cast<float>(p(i, 0)), static_cast<float>(p(i, 1)), static_cast<float>(p(i, 2))));
  return cloud;
}

void BM_PclIcpOneSeed(benchmark::State& state) {
  const Points3 Q = blob_surface(2048, 1);
  const Points3 P = partial_view(Q, random_pose(3, 0.2, 0.01), 0.001, 1000, 2);
  const auto source = to_pcl(P), target = to_pcl(Q);
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  icp.setMaxCorrespondenceDistance(0.02);
  icp.setMaximumIterations(30);
  icp.setInputTarget(target);
  pcl::PointCloud<pcl::PointXYZ> aligned;
  for (auto _ : state) {
    icp.setInputSource(source);
    icp.align(aligned);
    benchmark::DoNotOptimize(icp.getFinalTransformation());
  }
}
BENCHMARK(BM_PclIcpOneSeed)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sgbot::bench
