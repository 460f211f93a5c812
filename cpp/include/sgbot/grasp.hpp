// Antipodal grasp candidates for a parallel-jaw gripper on point clouds: surface normals, antipodal
// contact pairs, and the check and score of candidate gripper poses against the object's own cloud, the
// other objects' clouds and the table (a half-space z >= table height).
//
// Frames: a grasp pose is T_world_tcp, the gripper's tool centre point (midway between the finger pads)
// in the points' frame (z up). The gripper frame's z axis is the approach direction (palm -> object), its
// y axis the closing direction (the line between the pads), x completes a right-handed frame. The gripper
// is a set of axis-aligned boxes in that frame (fingers at full opening, palm, wrist); the closing region
// is the space between the pads.
#pragma once

#include "sgbot/types.hpp"

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

namespace sgbot {

/// An axis-aligned box of the gripper in the TCP frame, metres. `finger` is +1 for the finger on the +y
/// side, -1 for the one on -y (both move along y when the gripper closes), 0 for parts that do not move.
struct GripperBox {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero();
  Eigen::Vector3d hi = Eigen::Vector3d::Zero();
  int finger = 0;
};

/// The gripper's geometry (see python/sgbot/execute/grasp/gripper.py for the Panda's numbers).
struct GripperModel {
  std::vector<GripperBox> boxes;   ///< fingers at full opening, palm, wrist
  double opening = 0.08;           ///< distance between the pad faces fully open, metres
  double pad_half_width = 0.0088;  ///< closing region |x| <= this
  double pad_z_min = -0.0116;      ///< closing region z range (TCP frame)
  double pad_z_max = 0.0072;
  /// Throws std::invalid_argument naming the field that is wrong.
  void check() const;
};

struct GraspOptions {
  double table_height = 0.0;        ///< z of the table top (the half-space below is solid)
  double table_clearance = 0.001;   ///< every gripper corner stays this far above the table
  double approach_distance = 0.08;  ///< the straight approach from the pre-grasp, swept for collisions
  double friction_cone_deg = 30.0;  ///< contact normals within this angle of the closing line
  double min_width = 0.0;           ///< narrowest contact width accepted, metres
  double width_margin = 0.004;      ///< the width must stay below opening - width_margin
  int min_contact_points = 3;       ///< object points between the pads needed for a grasp
  double contact_patch = 0.003;     ///< points this close (along y) to an extreme form its contact
  /// The fingers' closing sweep stops this short of the contacts: points of the object no farther out
  /// than that above or beside the pads (its contact faces, with sensor noise) are not collisions.
  double closing_tolerance = 0.002;
  /// Contact normals from the outline seen along the approach (with oriented_normals, one of the two
  /// contacts must also pass on its surface normals: the side the camera saw).
  bool silhouette_normals = false;
  /// The median of the contact points' own normals must pass as well as their mean (always so with
  /// oriented_normals): for thin walls whose neighbourhoods mix both faces and the rim (a plate's).
  bool strict_contacts = false;
  /// The normals point out of the object (a solid's, oriented by the caller): each contact's normal
  /// must then face its own finger, which rejects a finger inside the solid (its interior holds no
  /// points to collide with), and so must the median of the contact points' own normals, which rejects
  /// a pinch across an edge (whose two faces' mean normal may lie along the closing line).
  bool oriented_normals = false;
  /// When the fully open hand collides, try again with the fingers opened only to the contact width
  /// plus this (metres; <= 0: never). The evaluation's `opening` says which was used.
  double preshape_margin = 0.0;
  /// The cloud's noise (sigma, metres) across its surface: > 0 places each contact 1.5 sigma inside its
  /// extreme point (the width is the distance between those); the collision checks still let the
  /// fingers touch every point out to the extremes.
  double surface_noise = 0.0;
  bool recentre = true;  ///< shift the pose along y so the fingers close symmetrically
  Eigen::Vector3d preferred_approach = Eigen::Vector3d(0, 0, -1);  ///< unit: best approach direction
  double clearance_cap = 0.02;                                     ///< clearance saturates here (metres)
  double weight_antipodal = 0.4, weight_width = 0.15, weight_approach = 0.25, weight_clearance = 0.2;
  int num_threads = 1;
  void check() const;
};

/// Why a candidate was rejected (ok when it was not). The first failed test wins, in this order.
enum class GraspVerdict : std::uint8_t {
  ok = 0,
  no_contact = 1,         ///< fewer than min_contact_points object points between the pads
  neighbour_between = 2,  ///< another object's points between the pads
  too_wide = 3,
  too_narrow = 4,
  not_antipodal = 5,  ///< a contact normal outside the friction cone
  table = 6,          ///< a gripper corner (at the grasp or on the approach) below the table
  object = 7,         ///< the object's own points inside the gripper (grasp, approach or closing)
  obstacle = 8,       ///< another object's points inside the gripper
};

struct GraspEvaluation {
  GraspVerdict verdict = GraspVerdict::no_contact;
  Transform pose = Transform::Identity();  ///< T_world_tcp after recentring
  double width = 0.0;                      ///< between the two contacts along y, metres (see surface_noise)
  double antipodal = 0.0;                  ///< min over both contacts of |cos(normal, y)|
  double clearance = 0.0;                  ///< min distance from the open gripper to other points
  double score = 0.0;                      ///< in [0, 1]; 0 when rejected
  Eigen::Vector3d contact_pos = Eigen::Vector3d::Zero();  ///< world contact on the +y finger
  Eigen::Vector3d contact_neg = Eigen::Vector3d::Zero();  ///< world contact on the -y finger
  int contact_points = 0;                                 ///< object points between the pads
  double opening = 0.0;      ///< how far the hand is open on the approach (the gripper's opening or less)
  double touch_width = 0.0;  ///< twice the farthest grasped point from the TCP along y (>= width)
};

/// Unit surface normals (unoriented: the sign is arbitrary) from the PCA of each point's k nearest
/// neighbours. (N, 3). Throws std::invalid_argument when k < 3 or the cloud has fewer than 3 points.
Points3 estimate_normals(const PointsView& points, int k, int num_threads);

struct AntipodalOptions {
  int samples = 200;                ///< seed points drawn (with a fixed generator)
  double min_width = 0.004;         ///< contact pairs at least this far apart
  double max_width = 0.076;         ///< and at most this
  double friction_cone_deg = 30.0;  ///< both normals and the line between the contacts within this cone
  double line_radius = 0.004;       ///< partner points within this distance of the seed's normal line
  std::uint32_t seed = 0;
  int num_threads = 1;
  void check() const;
};

/// Antipodal contact pairs (i, j): for each drawn seed point i and each sign of its normal, the farthest
/// point j along that normal line (within line_radius of it, between min_width and max_width away) whose
/// normal, like i's, lies within the friction cone of the line i -> j. At most 2 * samples pairs, in the
/// order of the draws; the same seed gives the same pairs for any num_threads.
std::vector<std::array<Index, 2>> sample_antipodal_pairs(const PointsView& points, const Points3& normals,
                                                         const AntipodalOptions& options);

/// The object's cloud (with normals) and the obstacles' cloud, indexed once, against which candidate
/// gripper poses are checked and scored.
class GraspScene {
 public:
  GraspScene(const PointsView& object, const Points3& normals, const PointsView& obstacles,
             GripperModel gripper, double cell_size = 0.015);
  ~GraspScene();
  GraspScene(GraspScene&&) noexcept;
  GraspScene& operator=(GraspScene&&) noexcept;

  const GripperModel& gripper() const;

  /// Checks and scores one pose T_world_tcp (rigid; the caller checks).
  GraspEvaluation evaluate(const Transform& pose, const GraspOptions& options) const;
  /// Every pose, parallel over options.num_threads; results in input order.
  std::vector<GraspEvaluation> evaluate(const std::vector<Transform>& poses,
                                        const GraspOptions& options) const;

  /// The gripper's boxes that must hold no point other than the grasped ones, for a grasp of `width` at
  /// `pose`: each open box, each box swept back along -z by the approach distance, and each finger's
  /// sweep from open to `closing_tolerance` short of the contacts. TCP frame. Exposed for tests.
  /// `opening` (<= the gripper's) is the pre-shaped opening on the approach (the fingers moved in).
  std::vector<GripperBox> swept_boxes(double width, double approach_distance, double closing_tolerance,
                                      double opening) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sgbot
