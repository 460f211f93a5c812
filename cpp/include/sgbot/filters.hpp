// Point-cloud filters: voxel-grid downsampling, statistical outlier removal, farthest-point sampling.
#pragma once

#include "sgbot/types.hpp"

#include <vector>

namespace sgbot {

/// Centroid of the points in each occupied voxel of edge `voxel_size` (metres, > 0); voxels are cubes
/// [i, i+1) * voxel_size in the points' own frame. Output order is the order in which voxels are first
/// met in the input, so the result is deterministic for a given input.
Points3 voxel_downsample(const PointsView& points, double voxel_size);

struct OutlierResult {
  Points3 points;                     ///< the kept points, in input order
  std::vector<Index> kept;            ///< their indices into the input
  std::vector<double> mean_distance;  ///< per input point: mean distance to its k nearest neighbours
};

/// Drops points whose mean distance to their `k` nearest neighbours exceeds mean + std_ratio * std of
/// that statistic over the cloud (PCL's StatisticalOutlierRemoval rule). Fewer than k+1 points: all kept.
OutlierResult remove_statistical_outliers(const PointsView& points, int k, double std_ratio, int num_threads);

/// Indices of `count` points chosen by farthest-point sampling from `start_index`; ties go to the lower
/// index. When count > N the first N indices are the full FPS order and the rest repeat it from the
/// start, so model inputs always get exactly `count` points.
std::vector<Index> farthest_point_sampling(const PointsView& points, Index count, Index start_index = 0);

}  // namespace sgbot
