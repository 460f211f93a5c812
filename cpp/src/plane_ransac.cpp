// The only translation unit of the core that includes PCL: its headers are heavy (a few seconds of
// compile time), so everything around the RANSAC call lives elsewhere.
#include "segment_internal.hpp"

#include <pcl/ModelCoefficients.h>
#include <pcl/PointIndices.h>
#include <pcl/console/print.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <cmath>
#include <memory>

namespace sgbot::detail {

std::optional<Eigen::Vector4d> ransac_plane(const std::vector<float>& xyz, const std::vector<int>& order,
                                            double distance, int iterations,
                                            const std::optional<Eigen::Vector3d>& axis,
                                            double max_angle_rad) {
  // PCL reports a failed fit on stderr as well; we report it as an exception instead.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  auto cloud = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  const std::size_t n = xyz.size() / 3;
  cloud->resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    (*cloud)[i].x = xyz[3 * i];
    (*cloud)[i].y = xyz[3 * i + 1];
    (*cloud)[i].z = xyz[3 * i + 2];
  }
  pcl::SACSegmentation<pcl::PointXYZ> segmentation(/*random=*/false);  // PCL's constant seed, 12345
  segmentation.setMethodType(pcl::SAC_RANSAC);
  segmentation.setDistanceThreshold(distance);
  segmentation.setMaxIterations(iterations);
  segmentation.setOptimizeCoefficients(false);  // the caller refits on its own inlier set
  segmentation.setNumberOfThreads(-1);          // no OpenMP: one thread, one answer
  if (axis) {
    segmentation.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
    segmentation.setAxis(axis->cast<float>());
    segmentation.setEpsAngle(max_angle_rad);
  } else {
    segmentation.setModelType(pcl::SACMODEL_PLANE);
  }
  segmentation.setInputCloud(cloud);
  segmentation.setIndices(std::make_shared<pcl::Indices>(order.begin(), order.end()));
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coefficients;
  segmentation.segment(inliers, coefficients);
  if (coefficients.values.size() != 4 || inliers.indices.size() < 3) return std::nullopt;
  Eigen::Vector4d plane(coefficients.values[0], coefficients.values[1], coefficients.values[2],
                        coefficients.values[3]);
  const double norm = plane.head<3>().norm();
  if (!(norm > 0.0) || !plane.allFinite()) return std::nullopt;
  return plane / norm;
}

}  // namespace sgbot::detail
