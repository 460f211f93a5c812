# Typed stub of the compiled extension sgbot._core. Its names are private: use the sgbot package.
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

def _backproject(
    depth: np.ndarray,
    K: F64,
    T_world_camera: F64 | None,
    depth_min: float,
    depth_max: float,
    depth_scale: float,
) -> F64: ...
def _backproject_instances(
    depth: np.ndarray,
    labels: npt.NDArray[np.int32],
    K: F64,
    T_world_camera: F64 | None,
    depth_min: float,
    depth_max: float,
    depth_scale: float,
    erode_pixels: int,
    ignore_labels: list[int],
) -> tuple[F64, npt.NDArray[np.int32], I64]: ...
def _voxel_downsample(points: F64, voxel_size: float) -> F64: ...
def _remove_statistical_outliers(
    points: F64, k: int, std_ratio: float, num_threads: int
) -> tuple[F64, I64, F64]: ...
def _farthest_point_sampling(points: F64, count: int, start_index: int) -> I64: ...

class _KDTree:
    def __init__(self, points: F64, leaf_size: int) -> None: ...
    @property
    def size(self) -> int: ...
    @property
    def points(self) -> F64: ...
    def query(self, x: F64, k: int, max_distance: float, num_threads: int) -> tuple[F64, I64]: ...
    def query_radius(self, x: F64, r: float, sort: bool, num_threads: int) -> tuple[I64, F64, I64]: ...

class _MatchOptions:
    max_correspondence_distance: float
    max_iterations: int
    translation_tolerance: float
    rotation_tolerance: float
    relative_score_tolerance: float
    coarse_points: int
    coarse_iterations: int
    coarse_distance_factor: float
    refine_top: int
    num_threads: int
    align_centroids: bool
    def __init__(self) -> None: ...
    def check(self) -> None: ...

def _match(P: F64, Q: F64, seeds: F64, options: _MatchOptions) -> dict[str, Any]: ...
def _match_batch(
    Ps: list[F64], Qs: list[F64], seeds: F64, options: _MatchOptions
) -> list[dict[str, Any]]: ...
def _euler_grid_rotations(values: list[float]) -> F64: ...
def _yaw_rotations(count: int, flip: bool) -> F64: ...
def _distinct_rotations(rotations: F64, tol: float) -> list[int]: ...
def _occupancy_distances(
    goals: list[F64],
    others: list[F64],
    projected: bool,
    max_distance: float,
    skip: npt.NDArray[np.bool_] | None,
    num_threads: int,
) -> F64: ...

class _ConvexHull:
    def __init__(self, points: F64) -> None: ...
    @property
    def vertices(self) -> F64: ...
    @property
    def triangles(self) -> npt.NDArray[np.int32]: ...
    @property
    def volume(self) -> float: ...
    def collide(self, T_world_a: F64, other: _ConvexHull, T_world_b: F64) -> bool: ...
    def distance(self, T_world_a: F64, other: _ConvexHull, T_world_b: F64) -> float: ...
    def collide_many(
        self, T_world_a: F64, others: list[_ConvexHull], T_world_others: F64
    ) -> npt.NDArray[np.bool_]: ...

class _LayoutProblem:
    def __init__(
        self, num_nodes: int, weights: tuple[float, float, float, float, float], terms: dict[str, Any]
    ) -> None: ...
    def cost(
        self, P: F64, soft: float, pull: float, home: F64 | None, variable: I64
    ) -> tuple[float, F64]: ...
    def minimize(
        self,
        P0: F64,
        variable: I64,
        lo: F64,
        hi: F64,
        soft: float,
        pull: float,
        home: F64 | None,
        max_iter: int,
    ) -> tuple[F64, float, int, int]: ...

def _fit_plane(
    points: F64,
    distance: float,
    iterations: int,
    axis: F64 | None,
    max_angle_deg: float,
    viewpoint: F64 | None,
    seed: int,
    refine_iterations: int,
) -> tuple[F64, float, I64]: ...

class _TabletopOptions:
    depth_min: float
    depth_max: float
    plane: F64 | None
    axis: F64 | None
    max_angle_deg: float
    plane_distance: float
    plane_iterations: int
    sample_stride: int
    min_table_share: float
    max_height: float
    certain_height: float
    min_height: float
    colour_min_height: float
    colour_distance: float
    smooth_pixels: int
    neighbour_distance: float
    edge_chroma: float
    min_pixels: int
    seed: int
    num_threads: int
    def __init__(self) -> None: ...
    def check(self) -> None: ...

def _segment_tabletop(
    depth: npt.NDArray[np.float32],
    K: F64,
    rgb: npt.NDArray[np.uint8] | None,
    options: _TabletopOptions,
) -> dict[str, Any]: ...
def _estimate_normals(points: F64, k: int, num_threads: int) -> F64: ...

class _AntipodalOptions:
    samples: int
    min_width: float
    max_width: float
    friction_cone_deg: float
    line_radius: float
    seed: int
    num_threads: int
    def __init__(self) -> None: ...
    def check(self) -> None: ...

def _sample_antipodal_pairs(points: F64, normals: F64, options: _AntipodalOptions) -> I64: ...

class _GraspOptions:
    table_height: float
    table_clearance: float
    approach_distance: float
    friction_cone_deg: float
    min_width: float
    width_margin: float
    min_contact_points: int
    contact_patch: float
    closing_tolerance: float
    oriented_normals: bool
    preshape_margin: float
    surface_noise: float
    strict_contacts: bool
    silhouette_normals: bool
    recentre: bool
    preferred_approach: F64
    clearance_cap: float
    weight_antipodal: float
    weight_width: float
    weight_approach: float
    weight_clearance: float
    num_threads: int
    def __init__(self) -> None: ...
    def check(self) -> None: ...

class _GraspScene:
    def __init__(
        self,
        points: F64,
        normals: F64,
        obstacles: F64,
        boxes: F64,
        fingers: npt.NDArray[np.int32],
        opening: float,
        pad_half_width: float,
        pad_z_min: float,
        pad_z_max: float,
        cell_size: float,
    ) -> None: ...
    def evaluate(self, poses: F64, options: _GraspOptions) -> dict[str, np.ndarray]: ...
    def swept_boxes(
        self, width: float, approach_distance: float, closing_tolerance: float, opening: float
    ) -> tuple[F64, npt.NDArray[np.int32]]: ...
