#include "oracle.hpp"

#include "sgbot/grasp.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace sgbot {
namespace {

// A Panda-like hand: two fingers (8 cm apart when open) and a palm, TCP frame (z approach, y closing).
GripperModel test_gripper() {
  GripperModel g;
  g.opening = 0.08;
  g.pad_half_width = 0.009;
  g.pad_z_min = -0.012;
  g.pad_z_max = 0.007;
  g.boxes.push_back({Eigen::Vector3d(-0.009, 0.04, -0.047), Eigen::Vector3d(0.009, 0.06, 0.007), 1});
  g.boxes.push_back({Eigen::Vector3d(-0.009, -0.06, -0.047), Eigen::Vector3d(0.009, -0.04, 0.007), -1});
  g.boxes.push_back({Eigen::Vector3d(-0.03, -0.1, -0.13), Eigen::Vector3d(0.03, 0.1, -0.047), 0});
  return g;
}

// Points on the surface of an axis-aligned box centred at c with half extents h, about `step` apart.
Points3 box_surface(const Eigen::Vector3d& c, const Eigen::Vector3d& h, double step) {
  std::vector<Eigen::Vector3d> pts;
  for (int axis = 0; axis < 3; ++axis)
    for (int side = -1; side <= 1; side += 2) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (double a = -h[u]; a <= h[u] + 1e-12; a += step)
        for (double b = -h[v]; b <= h[v] + 1e-12; b += step) {
          Eigen::Vector3d p = c;
          p[axis] += side * h[axis];
          p[u] += a;
          p[v] += b;
          pts.push_back(p);
        }
    }
  Points3 out(static_cast<Index>(pts.size()), 3);
  for (std::size_t i = 0; i < pts.size(); ++i) out.row(static_cast<Index>(i)) = pts[i].transpose();
  return out;
}

// Top-down: approach -z (world), closing along world y.
Transform top_down(const Eigen::Vector3d& tcp) {
  Transform T = Transform::Identity();
  T.block<3, 1>(0, 0) = Eigen::Vector3d(-1, 0, 0);
  T.block<3, 1>(0, 1) = Eigen::Vector3d(0, 1, 0);
  T.block<3, 1>(0, 2) = Eigen::Vector3d(0, 0, -1);
  T.topRightCorner<3, 1>() = tcp;
  return T;
}

bool inside(const Eigen::Vector3d& q, const GripperBox& b) {
  return (q.array() >= b.lo.array()).all() && (q.array() <= b.hi.array()).all();
}

TEST(GraspNormals, PlaneAndSphere) {
  Points3 plane = test::random_cloud(400, 80, 0.05);
  plane.col(2).setZero();
  const Points3 n = estimate_normals(view_points(plane.data(), plane.rows()), 10, 2);
  for (Index i = 0; i < n.rows(); ++i) EXPECT_GT(std::abs(n(i, 2)), 0.999);
  Points3 sphere = test::random_cloud(2000, 81);
  for (Index i = 0; i < sphere.rows(); ++i) sphere.row(i).normalize();
  sphere *= 0.05;
  const Points3 m = estimate_normals(view_points(sphere.data(), sphere.rows()), 12, 1);
  for (Index i = 0; i < m.rows(); ++i)
    EXPECT_GT(std::abs(m.row(i).dot(sphere.row(i).normalized())), 0.98) << i;
  EXPECT_THROW(estimate_normals(view_points(plane.data(), 2), 10, 1), std::invalid_argument);
}

TEST(GraspAntipodal, HandMadePairAcrossABox) {
  // A 3 cm (y) x 2 cm x 2 cm box: antipodal pairs are across its faces, the y pair 3 cm apart.
  const Points3 box = box_surface(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.01, 0.015, 0.01), 0.002);
  const Points3 normals = estimate_normals(view_points(box.data(), box.rows()), 8, 1);
  AntipodalOptions o;
  o.samples = 100;
  o.seed = 3;
  const auto pairs = sample_antipodal_pairs(view_points(box.data(), box.rows()), normals, o);
  ASSERT_FALSE(pairs.empty());
  int across_y = 0;
  for (const auto& pr : pairs) {
    const Eigen::Vector3d d = box.row(pr[1]) - box.row(pr[0]);
    // the line between the contacts is within the cone of both normals (the definition)
    EXPECT_GE(std::abs(d.normalized().dot(normals.row(pr[0]).transpose())),
              std::cos(30.0 * M_PI / 180) - 1e-9);
    EXPECT_GE(std::abs(d.normalized().dot(normals.row(pr[1]).transpose())),
              std::cos(30.0 * M_PI / 180) - 1e-9);
    EXPECT_LE(d.norm(), o.max_width + o.line_radius);
    if (std::abs(d.y()) > 0.029) ++across_y;
  }
  EXPECT_GT(across_y, 0);
  o.num_threads = 3;
  EXPECT_EQ(sample_antipodal_pairs(view_points(box.data(), box.rows()), normals, o), pairs);
  // Narrower than every face pair: nothing.
  o.max_width = 0.015;
  EXPECT_TRUE(sample_antipodal_pairs(view_points(box.data(), box.rows()), normals, o).empty());
}

TEST(GraspScene, HandMadeTopDownGrasps) {
  const Eigen::Vector3d centre(0, 0, 0.02);
  const Points3 block = box_surface(centre, Eigen::Vector3d(0.02, 0.015, 0.02), 0.002);
  const Points3 normals = estimate_normals(view_points(block.data(), block.rows()), 8, 1);
  const Points3 none(0, 3);
  const GraspScene scene(view_points(block.data(), block.rows()), normals, view_points(none.data(), 0),
                         test_gripper());
  GraspOptions o;
  // The TCP 1 cm below the block's top, 3 mm off centre: recentred, 3 cm wide, antipodal.
  const GraspEvaluation e = scene.evaluate(top_down(Eigen::Vector3d(0, 0.003, 0.03)), o);
  ASSERT_EQ(e.verdict, GraspVerdict::ok);
  EXPECT_NEAR(e.width, 0.03, 1e-9);
  EXPECT_NEAR(e.pose(1, 3), 0.0, 1e-9);
  EXPECT_GT(e.antipodal, 0.95);  // the patch reaches the box's edges, whose normals lean
  EXPECT_NEAR(e.contact_pos.y() - e.contact_neg.y(), 0.03, 1e-9);
  EXPECT_GT(e.score, 0.5);
  // Too deep: the fingertips (7 mm past the TCP) go below the table.
  EXPECT_EQ(scene.evaluate(top_down(Eigen::Vector3d(0, 0, 0.005)), o).verdict, GraspVerdict::table);
  // Too shallow: the palm reaches the block's top.
  EXPECT_EQ(scene.evaluate(top_down(Eigen::Vector3d(0, 0, 0.07)), o).verdict, GraspVerdict::no_contact);
  // A part of the object overhanging where a finger comes down: hit on the approach.
  Points3 overhang(block.rows() + 1, 3);
  overhang << block, Eigen::RowVector3d(0, 0.05, 0.2);  // above the palm, in its approach
  const GraspScene overhung(view_points(overhang.data(), overhang.rows()),
                            estimate_normals(view_points(overhang.data(), overhang.rows()), 8, 1),
                            view_points(none.data(), 0), test_gripper());
  EXPECT_EQ(overhung.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o).verdict, GraspVerdict::object);
  o.approach_distance = 0.0;
  EXPECT_EQ(overhung.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o).verdict, GraspVerdict::ok);
  o.approach_distance = 0.08;
  // Turned by 90 degrees about the approach: 4 cm across, still fits; a 9 cm block does not.
  Transform turned = top_down(Eigen::Vector3d(0, 0, 0.03));
  turned.topLeftCorner<3, 3>() =
      turned.topLeftCorner<3, 3>() * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_NEAR(scene.evaluate(turned, o).width, 0.04, 1e-9);
  const Points3 wide = box_surface(centre, Eigen::Vector3d(0.02, 0.045, 0.02), 0.002);
  const GraspScene wide_scene(view_points(wide.data(), wide.rows()),
                              estimate_normals(view_points(wide.data(), wide.rows()), 8, 1),
                              view_points(none.data(), 0), test_gripper());
  EXPECT_NE(wide_scene.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o).verdict, GraspVerdict::ok);
  // A neighbour's point where a finger comes down, or between the fingers.
  Points3 neighbour(1, 3);
  neighbour << 0, 0.05, 0.03;
  const GraspScene crowded(view_points(block.data(), block.rows()), normals, view_points(neighbour.data(), 1),
                           test_gripper());
  EXPECT_EQ(crowded.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o).verdict, GraspVerdict::obstacle);
  neighbour << 0, 0.03, 0.03;
  const GraspScene between(view_points(block.data(), block.rows()), normals, view_points(neighbour.data(), 1),
                           test_gripper());
  EXPECT_EQ(between.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o).verdict,
            GraspVerdict::neighbour_between);
}

TEST(GraspScene, VerdictsMatchABruteForcePointInBoxOracle) {
  const Points3 block = box_surface(Eigen::Vector3d(0, 0, 0.03), Eigen::Vector3d(0.012, 0.02, 0.03), 0.003);
  const Points3 normals = estimate_normals(view_points(block.data(), block.rows()), 8, 1);
  Points3 obstacles = test::random_cloud(150, 90, 0.15);
  obstacles.col(2) = obstacles.col(2).array().abs();
  // Keep the obstacles off the block itself.
  std::vector<Index> keep;
  for (Index i = 0; i < obstacles.rows(); ++i)
    if (std::abs(obstacles(i, 0)) > 0.06 || std::abs(obstacles(i, 1)) > 0.07) keep.push_back(i);
  const Points3 obs = obstacles(keep, Eigen::all);
  const GraspScene scene(view_points(block.data(), block.rows()), normals,
                         view_points(obs.data(), obs.rows()), test_gripper(), 0.01);
  std::mt19937 rng(91);
  std::uniform_real_distribution<double> angle(-0.3, 0.3), shift(-0.01, 0.01), height(0.01, 0.07);
  std::vector<Transform> poses;
  for (int k = 0; k < 400; ++k) {
    Transform T = top_down(Eigen::Vector3d(shift(rng), shift(rng), height(rng)));
    T.topLeftCorner<3, 3>() =
        test::pose(angle(rng), angle(rng), 3 * angle(rng), Eigen::Vector3d::Zero()).topLeftCorner<3, 3>() *
        T.topLeftCorner<3, 3>();
    poses.push_back(T);
  }
  GraspOptions o;
  o.num_threads = 2;
  o.preshape_margin = 0.02;  // the oracle sees the boxes of whichever opening was used
  const auto evals = scene.evaluate(poses, o);
  int seen[9] = {0};
  for (std::size_t k = 0; k < evals.size(); ++k) {
    const GraspEvaluation& e = evals[k];
    ++seen[static_cast<int>(e.verdict)];
    if (e.verdict != GraspVerdict::ok && e.verdict != GraspVerdict::object &&
        e.verdict != GraspVerdict::obstacle)
      continue;
    const Eigen::Matrix3d R = e.pose.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = e.pose.topRightCorner<3, 1>();
    const auto boxes = scene.swept_boxes(e.touch_width, o.approach_distance, o.closing_tolerance, e.opening);
    const GripperModel& g = scene.gripper();
    bool object_hit = false, obstacle_hit = false;
    for (Index i = 0; i < block.rows(); ++i) {
      const Eigen::Vector3d q = R.transpose() * (block.row(i).transpose() - t);
      const bool grasped = std::abs(q.x()) <= g.pad_half_width && q.z() >= g.pad_z_min &&
                           q.z() <= g.pad_z_max && std::abs(q.y()) <= 0.5 * e.touch_width + 1e-9;
      for (const auto& b : boxes) object_hit |= !grasped && inside(q, b);
    }
    for (Index i = 0; i < obs.rows(); ++i) {
      const Eigen::Vector3d q = R.transpose() * (obs.row(i).transpose() - t);
      for (const auto& b : boxes) obstacle_hit |= inside(q, b);
    }
    EXPECT_EQ(e.verdict == GraspVerdict::object, object_hit) << k;
    if (!object_hit) {
      EXPECT_EQ(e.verdict == GraspVerdict::obstacle, obstacle_hit) << k;
    }
  }
  // The random poses exercise every verdict that matters here.
  EXPECT_GT(seen[static_cast<int>(GraspVerdict::ok)], 0);
  EXPECT_GT(seen[static_cast<int>(GraspVerdict::object)], 0);
  EXPECT_GT(seen[static_cast<int>(GraspVerdict::obstacle)], 0);
  EXPECT_GT(seen[static_cast<int>(GraspVerdict::table)], 0);
  // The same verdicts on one thread.
  o.num_threads = 1;
  const auto serial = scene.evaluate(poses, o);
  for (std::size_t k = 0; k < evals.size(); ++k) EXPECT_EQ(serial[k].verdict, evals[k].verdict);
}

TEST(GraspScene, SurfaceNoiseWidthIsCloserToTheTrueWidth) {
  // A 3 cm block whose two y faces are noisy (sigma 2 mm): the extremes overstate the width by 2-3
  // sigma a side, the surfaces 1.5 sigma inside them much less; the fingers may touch the extremes.
  Points3 block = box_surface(Eigen::Vector3d(0, 0, 0.02), Eigen::Vector3d(0.02, 0.015, 0.02), 0.002);
  std::mt19937 rng(95);
  std::normal_distribution<double> noise(0.0, 0.002);
  for (Index i = 0; i < block.rows(); ++i)
    if (std::abs(std::abs(block(i, 1)) - 0.015) < 1e-9) block(i, 1) += noise(rng);
  const Points3 none(0, 3);
  const GraspScene scene(view_points(block.data(), block.rows()),
                         estimate_normals(view_points(block.data(), block.rows()), 12, 1),
                         view_points(none.data(), 0), test_gripper());
  GraspOptions o;
  o.friction_cone_deg = 45.0;
  const GraspEvaluation raw = scene.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o);
  o.surface_noise = 0.002;
  const GraspEvaluation robust = scene.evaluate(top_down(Eigen::Vector3d(0, 0, 0.03)), o);
  ASSERT_EQ(raw.verdict, GraspVerdict::ok);
  ASSERT_EQ(robust.verdict, GraspVerdict::ok);
  EXPECT_GT(raw.width, 0.037);
  EXPECT_NEAR(robust.width, raw.width - 0.006, 0.0005);  // recentred: the same points between the pads
  EXPECT_GE(robust.width, 0.03);                         // never narrower than the true block
  EXPECT_LT(robust.width - 0.03, raw.width - 0.03 - 0.005);
  EXPECT_NEAR(robust.touch_width, raw.width, 0.0005);
}

// Points on the plane through c spanned by unit u and v, |a| <= hu, |b| <= hv, `step` apart, with
// normal n (outward).
void add_face(std::vector<Eigen::Vector3d>& pts, std::vector<Eigen::Vector3d>& nrm, const Eigen::Vector3d& c,
              const Eigen::Vector3d& u, double hu, const Eigen::Vector3d& v, double hv, double step) {
  const Eigen::Vector3d n = u.cross(v).normalized();
  for (double a = -hu; a <= hu + 1e-12; a += step)
    for (double b = -hv; b <= hv + 1e-12; b += step) {
      pts.push_back(c + a * u + b * v);
      nrm.push_back(n);
    }
}

Points3 rows(const std::vector<Eigen::Vector3d>& v) {
  Points3 out(static_cast<Index>(v.size()), 3);
  for (std::size_t i = 0; i < v.size(); ++i) out.row(static_cast<Index>(i)) = v[i].transpose();
  return out;
}

TEST(GraspScene, AnOutlineHoldsTheFarContactTheSurfaceTheNearOne) {
  // A 4 cm (y) block seen from -y only: its top and its -y face. Across it from above at the top edge,
  // the far (+y) contact is only the top's edge: an outline. A wedge whose seen face leans 45 degrees
  // has the same outline but a near contact that slips.
  for (const bool wedge : {false, true}) {
    std::vector<Eigen::Vector3d> pts, nrm;
    const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                          z = Eigen::Vector3d::UnitZ();
    add_face(pts, nrm, Eigen::Vector3d(0, 0, 0.06), x, 0.02, y, 0.02, 0.002);  // top, normal +z
    if (wedge) {
      const Eigen::Vector3d down = (-z - y).normalized();  // the seen face runs down and out to -y
      add_face(pts, nrm, Eigen::Vector3d(0, -0.02, 0.06) + 0.02 * down, down, 0.02, x, 0.02, 0.002);
    } else {
      add_face(pts, nrm, Eigen::Vector3d(0, -0.02, 0.03), x, 0.02, z, 0.03, 0.002);  // -y face, normal -y
    }
    const Points3 p = rows(pts), n = rows(nrm), none(0, 3);
    const GraspScene scene(view_points(p.data(), p.rows()), n, view_points(none.data(), 0), test_gripper());
    GraspOptions o;
    o.oriented_normals = true;
    const Transform T = top_down(Eigen::Vector3d(0, 0, 0.055));
    EXPECT_EQ(scene.evaluate(T, o).verdict, GraspVerdict::not_antipodal);  // surface normals alone
    o.silhouette_normals = true;
    const GraspEvaluation e = scene.evaluate(T, o);
    EXPECT_EQ(e.verdict, wedge ? GraspVerdict::not_antipodal : GraspVerdict::ok) << wedge;
    if (!wedge) {
      EXPECT_NEAR(e.width, 0.04, 1e-9);
    }
  }
}

TEST(GraspScene, APinchAcrossAnEdgeIsNotAntipodal) {
  // A solid's top edge pinched with the closing line at 45 degrees to both faces: the mean normal of
  // the patch (1 cm of the top and 1 cm of the side, with the edge between) lies along the line,
  // its points' own normals do not. The other finger holds a face square to the line.
  std::vector<Eigen::Vector3d> pts, nrm;
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d edge(0, 0.03, 0.2), out = (y + z).normalized(), along = (y - z).normalized();
  add_face(pts, nrm, edge - 0.005 * y, x, 0.03, y, 0.005, 0.002);  // top strip, normal +z
  add_face(pts, nrm, edge - 0.005 * z, z, 0.005, x, 0.03, 0.002);  // side strip, normal +y
  for (std::size_t i = 0; i < nrm.size(); ++i)                     // the edge's points: both faces' mean
    if (std::abs(pts[i].y() - 0.03) < 1e-9 && std::abs(pts[i].z() - 0.2) < 1e-9) nrm[i] = out;
  add_face(pts, nrm, edge - 0.02 * out, along, 0.004, x, 0.03, 0.002);  // the far face, normal -out
  const Points3 p = rows(pts), n = rows(nrm), none(0, 3);
  const GraspScene scene(view_points(p.data(), p.rows()), n, view_points(none.data(), 0), test_gripper());
  Transform T = Transform::Identity();
  T.block<3, 1>(0, 1) = out;    // closing out of the edge
  T.block<3, 1>(0, 2) = along;  // approach from above +y, down and in
  T.block<3, 1>(0, 0) = out.cross(along);
  T.topRightCorner<3, 1>() = edge - 0.01 * out;
  GraspOptions o;
  o.approach_distance = 0.0;
  const GraspEvaluation loose = scene.evaluate(T, o);
  o.strict_contacts = true;
  const GraspEvaluation strict = scene.evaluate(T, o);
  EXPECT_GT(loose.antipodal, 0.95);
  EXPECT_LT(strict.antipodal, std::cos(30.0 * M_PI / 180.0));
  EXPECT_EQ(strict.verdict, GraspVerdict::not_antipodal);
}

TEST(GraspScene, OrientedNormalsKeepFingersOutOfSolids) {
  // A 6 cm solid block grasped across its top corner with a tilted closing line: the lower finger ends
  // inside the block, where no surface point is. Unoriented normals cannot tell; outward ones can.
  const Eigen::Vector3d centre(0, 0.05, 0.15), half(0.03, 0.08, 0.03);  // held up: the palm spans 20 cm
  const Points3 block = box_surface(centre, half, 0.002);
  Points3 outward(block.rows(), 3);
  for (Index i = 0; i < block.rows(); ++i) {
    const Eigen::Vector3d d = (block.row(i).transpose() - centre).cwiseQuotient(half);
    Eigen::Index axis = 0;
    d.cwiseAbs().maxCoeff(&axis);
    outward.row(i).setZero();
    outward(i, axis) = d[axis] > 0 ? 1.0 : -1.0;
  }
  Points3 none(0, 3);
  const GraspScene scene(view_points(block.data(), block.rows()), outward, view_points(none.data(), 0),
                         test_gripper());
  // Approach from +y (horizontal), closing vertical: pads above and below the top face's edge strip.
  Transform T = Transform::Identity();
  T.block<3, 1>(0, 2) = Eigen::Vector3d(0, -1, 0);
  T.block<3, 1>(0, 1) = Eigen::Vector3d(0, 0, -1);
  T.block<3, 1>(0, 0) = T.block<3, 1>(0, 1).cross(T.block<3, 1>(0, 2));
  T.topRightCorner<3, 1>() = Eigen::Vector3d(0, 0.01, 0.18);  // the pads hold only a strip of the top face
  GraspOptions o;
  o.recentre = false;
  o.approach_distance = 0.0;  // as if the face it came through had not been seen
  const GraspEvaluation loose = scene.evaluate(T, o);
  o.oriented_normals = true;
  const GraspEvaluation strict = scene.evaluate(T, o);
  EXPECT_GT(loose.antipodal, 0.99);  // unoriented, both contacts look antipodal
  EXPECT_NE(loose.verdict, GraspVerdict::not_antipodal);
  EXPECT_EQ(strict.verdict, GraspVerdict::not_antipodal);
  // Across the block's 6 cm from above, both normals face their fingers.
  Transform across = top_down(Eigen::Vector3d(0, 0.05, 0.17));
  across.topLeftCorner<3, 3>() =
      across.topLeftCorner<3, 3>() * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const GraspEvaluation top = scene.evaluate(across, o);
  EXPECT_EQ(top.verdict, GraspVerdict::ok);
  EXPECT_NEAR(top.width, 0.06, 1e-9);
}

}  // namespace
}  // namespace sgbot
