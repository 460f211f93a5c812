// Runs PCL's IterativeClosestPoint (or sgbot::match) over every seed of every case in a cases file and
// prints per-case seconds and the chosen T. benchmarks/bench_match.py writes the file and reads the
// output, so PCL is measured on exactly the data the Python libraries get.
//
// File format (little-endian): "SGBC", int32 cases, int32 seeds, seeds x 9 float64 (row-major R);
// then per case int32 nP, int32 nQ, nP x 3 float64, nQ x 3 float64.
// Usage: sgbot_bench_cases FILE pcl|sgbot MAX_ITERATIONS MAX_CORRESPONDENCE
#include "sgbot/kdtree.hpp"
#include "sgbot/match.hpp"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using sgbot::Index;
using sgbot::Points3;

template <class T>
T read(std::ifstream& in) {
  T v;
  in.read(reinterpret_cast<char*>(&v), sizeof(T));
  if (!in) throw std::runtime_error("truncated cases file");
  return v;
}

Points3 read_points(std::ifstream& in, int n) {
  Points3 p(n, 3);
  in.read(reinterpret_cast<char*>(p.data()),
          static_cast<std::streamsize>(sizeof(double) * 3 * static_cast<std::size_t>(n)));
  if (!in) throw std::runtime_error("truncated cases file");
  return p;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr to_pcl(const Points3& p) {
  auto cloud = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->reserve(static_cast<std::size_t>(p.rows()));
  for (Index i = 0; i < p.rows(); ++i)
    cloud->push_back(
        pcl::PointXYZ(static_cast<float>(p(i, 0)), static_cast<float>(p(i, 1)), static_cast<float>(p(i, 2))));
  return cloud;
}

// The selection criterion every tool is judged by: mean over P of min(d^2, d_max^2).
double truncated_score(const Points3& P, const sgbot::KDTree& tree, const Eigen::Matrix4d& T, double d_max) {
  Points3 moved = (P * T.topLeftCorner<3, 3>().transpose()).rowwise() + T.topRightCorner<3, 1>().transpose();
  std::vector<double> d;
  std::vector<Index> idx;
  tree.query(sgbot::view_points(moved.data(), moved.rows()), 1, std::numeric_limits<double>::infinity(), 1, d,
             idx);
  double s = 0.0;
  for (double x : d) s += std::min(x * x, d_max * d_max);
  return s / static_cast<double>(P.rows());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::cerr << "usage: " << argv[0] << " FILE pcl|sgbot MAX_ITERATIONS MAX_CORRESPONDENCE\n";
    return 2;
  }
  const std::string method = argv[2];
  const int max_iterations = std::stoi(argv[3]);
  const double d_max = std::stod(argv[4]);
  std::ifstream in(argv[1], std::ios::binary);
  char magic[4];
  in.read(magic, 4);
  if (!in || std::memcmp(magic, "SGBC", 4) != 0) {
    std::cerr << "not a cases file: " << argv[1] << "\n";
    return 2;
  }
  const int cases = read<std::int32_t>(in), num_seeds = read<std::int32_t>(in);
  std::vector<Eigen::Matrix3d> seeds(static_cast<std::size_t>(num_seeds));
  for (auto& R : seeds)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) R(i, j) = read<double>(in);
  for (int c = 0; c < cases; ++c) {
    const int nP = read<std::int32_t>(in), nQ = read<std::int32_t>(in);
    const Points3 P = read_points(in, nP), Q = read_points(in, nQ);
    Eigen::Matrix4d best_T = Eigen::Matrix4d::Identity();
    const auto start = std::chrono::steady_clock::now();
    if (method == "pcl") {
      // Target search tree built once per case, as a user of PCL would.
      const auto source = to_pcl(P), target = to_pcl(Q);
      const sgbot::KDTree tree(sgbot::view_points(Q.data(), Q.rows()));
      pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
      icp.setMaxCorrespondenceDistance(d_max);
      icp.setMaximumIterations(max_iterations);
      icp.setInputTarget(target);
      icp.setInputSource(source);
      const Eigen::Vector3d cP = P.colwise().mean().transpose(), cQ = Q.colwise().mean().transpose();
      double best = std::numeric_limits<double>::infinity();
      pcl::PointCloud<pcl::PointXYZ> aligned;
      for (const auto& R0 : seeds) {
        Eigen::Matrix4f guess = Eigen::Matrix4f::Identity();
        guess.topLeftCorner<3, 3>() = R0.cast<float>();
        guess.topRightCorner<3, 1>() = (cQ - R0 * cP).cast<float>();
        icp.align(aligned, guess);
        const Eigen::Matrix4d T = icp.getFinalTransformation().cast<double>();
        const double s = truncated_score(P, tree, T, d_max);
        if (s < best) {
          best = s;
          best_T = T;
        }
      }
    } else if (method == "sgbot") {
      sgbot::MatchOptions o;
      o.max_correspondence_distance = d_max;
      best_T = sgbot::match(sgbot::view_points(P.data(), P.rows()), sgbot::view_points(Q.data(), Q.rows()),
                            seeds, o)
                   .T;
    } else {
      std::cerr << "method must be pcl or sgbot\n";
      return 2;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("%d %.9f", c, seconds);
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) std::printf(" %.12g", best_T(i, j));
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}
