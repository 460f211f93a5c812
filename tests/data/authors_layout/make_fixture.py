"""Writes the tiny fixture of the authors' SG-Bot dataset layout in this folder (run once; the
files are committed).  It follows the layout of their ``dataset.md`` and the conventions of
their code (see ``python/sgbot/data/authors.py``): one table ``tab01``, one scene with an
initial and a goal state (2 views / 1 view), a bowl and a tablespoon on a table, 32x24 images.

    PYTHONPATH=python .venv/bin/python tests/data/authors_layout/make_fixture.py

The seg masks are written with the OpenEXR library when it is importable (ZIP compression),
else with sgbot's own EXR writer.
"""

import json
import pickle
import shutil
from pathlib import Path

import numpy as np

from sgbot.base.transforms import pose_matrix
from sgbot.data.exr import encode_exr
from sgbot.data.png import encode_png
from sgbot.sim.camera import FixedCamera, look_at
from sgbot.sim.meshes import box_mesh, lathe, shell_profile
from sgbot.sim.objects import PHYSICS, ObjectModel
from sgbot.sim.scene import Scene

HERE = Path(__file__).resolve().parent
W, H = 32, 24
PREFIX = "tab01_0001_2_scene-X-bowl-X"
STATES = {"initial": PREFIX, "goal": PREFIX + "_type-X-in-X_goal"}
SCALE = 0.5  # the stored meshes are twice the real size; local_to_world_matrix scales them down
GID = {"bowl": 17, "tablespoon": 5, "support_table": 109}
CLASS_ID = {"bowl": 6, "tablespoon": 3, "support_table": 13}  # the mask values


def meshes():
    """Mesh-frame meshes (origin at the bottom centre, stored at 1/SCALE size)."""
    outer = np.array([[0.03, 0.0], [0.045, 0.02], [0.06, 0.05]])
    bowl = lathe(shell_profile(outer, 0.004, 0.006), sections=10).scaled(1 / SCALE)
    spoon = box_mesh([0.17, 0.035, 0.01]).translated([0, 0, 0.005]).scaled(1 / SCALE)
    return {"bowl": bowl, "tablespoon": spoon}


def poses():
    """World pose of each object's (scaled) mesh frame per state."""
    return {
        "initial": {
            "bowl": pose_matrix(-0.12, 0.05, 0.0, 0.4),
            "tablespoon": pose_matrix(0.15, -0.05, 0.0, 0.5),
        },
        "goal": {
            "bowl": pose_matrix(-0.12, 0.05, 0.0, 0.4),
            "tablespoon": pose_matrix(-0.12, -0.14, 0.0, 0.0),
        },
    }


def cams():
    return [
        look_at((0.0, 0.0, 0.0), 0.9, -90.0, 55.0, width=W, height=H, fov_y=45.0),
        look_at((0.0, 0.0, 0.0), 0.9, -60.0, 50.0, width=W, height=H, fov_y=45.0),
    ]


def col_major(T):
    return np.asarray(T, dtype=float).T.reshape(-1).tolist()


def obj_text(groups):
    lines, off = [], 1
    for name, m in groups.items():
        lines.append(f"o {name}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in m.vertices]
        lines += [f"f {a + off} {b + off} {c + off}" for a, b, c in m.faces]
        off += len(m.vertices)
    return "\n".join(lines) + "\n"


def write_exr(path, mask):
    try:
        import OpenEXR

        chans = {c: mask.astype(np.float32) for c in "RGB"}
        with OpenEXR.File(
            {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans
        ) as f:
            f.write(str(path))
    except ImportError:
        path.write_bytes(encode_exr({c: mask.astype(np.float32) for c in "RGB"}, compression="zip"))


def main():
    raw = HERE / "raw" / "tab01"
    if raw.exists():
        shutil.rmtree(raw)
    raw.mkdir(parents=True)
    ms = meshes()
    table = box_mesh([1.0, 0.8, 0.05]).translated([0, 0, -0.025])
    graphs = {}
    boxes = {}
    for state, name in STATES.items():
        world = {}
        objs = []
        for cls in ("bowl", "tablespoon"):
            M = poses()[state][cls].copy()
            M[:3, :3] *= SCALE
            wm = ms[cls].transformed(M)
            world[f"{cls}_1"] = wm
            lo, hi = wm.bounds
            p6 = [*(hi - lo), *((lo + hi) / 2)]
            objs.append(
                {
                    "class": cls,
                    "name": f"{cls}_1",
                    "global_id": GID[cls],
                    "class_id": CLASS_ID[cls],
                    "segmentation_id": len(objs) + 1,
                    "color": "#80a261",
                    "scale": SCALE,
                    "local_to_world_matrix": col_major(M),
                    "param6": [float(v) for v in p6],
                    "8points": [
                        [float(x), float(y), float(z)]
                        for z in (lo[2], hi[2])
                        for y in (lo[1], hi[1])
                        for x in (lo[0], hi[0])
                    ],
                }
            )
        world["2362ec48_support_table"] = table
        objs.append(
            {
                "class": "support_table",
                "name": "2362ec48_support_table",
                "global_id": GID["support_table"],
                "class_id": CLASS_ID["support_table"],
                "segmentation_id": 3,
                "color": "#a0522d",
                "scale": 1.0,
                "local_to_world_matrix": col_major(np.eye(4)),
                "param6": [1.0, 0.8, 0.05, 0.0, 0.0, -0.025],
            }
        )
        (raw / f"{name}.obj").write_text(obj_text(world))
        boxes[name] = {
            str(o["global_id"]): {"param6": o["param6"], "8points": o.get("8points", [])} for o in objs
        }
        with Scene() as s:
            nodes = {}
            for cls in ("bowl", "tablespoon"):
                lo, hi = world[f"{cls}_1"].bounds
                c = (lo + hi) / 2
                model = ObjectModel(
                    cls,
                    cls,
                    0,
                    world[f"{cls}_1"].translated(-c),
                    (box_mesh(hi - lo),),
                    (0.8, 0.3, 0.2, 1.0) if cls == "bowl" else (0.75, 0.75, 0.78, 1.0),
                    PHYSICS[cls],
                )
                nodes[cls] = s.add(model, pose_matrix(c[0], c[1], c[2], 0.0))
            views = cams() if state == "initial" else cams()[:1]
            for k, cam in enumerate(views, start=1):
                fixed = FixedCamera(W, H, cam.K, cam.T_world_camera)
                f = s.render(fixed, shadow=False)
                seg_ids = {
                    nodes["bowl"] + 1: CLASS_ID["bowl"],
                    nodes["tablespoon"] + 1: CLASS_ID["tablespoon"],
                    1: CLASS_ID["support_table"],
                }
                mask = np.zeros((H, W), dtype=np.float32)
                for sid, cid in seg_ids.items():
                    mask[f.seg == sid] = cid
                depth = np.where(f.seg > 0, f.depth, 0.0).astype(np.float32)
                K = cam.K
                T_gl = cam.T_world_camera @ np.diag([1.0, -1.0, -1.0, 1.0])
                doc = {
                    "camera_data": {
                        "width": W,
                        "height": H,
                        "segmentation_id": 0,
                        "camera_look_at": {"at": list(cam.target), "eye": list(cam.eye), "up": list(cam.up)},
                        "camera_view_matrix": col_major(np.linalg.inv(T_gl)),
                        "camera_local_to_world_matrix": col_major(T_gl),
                        "location_world": T_gl[:3, 3].tolist(),
                        "intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]},
                    },
                    "objects": objs,
                }
                base = raw / f"{name}_view-{k}"
                Path(f"{base}.json").write_text(json.dumps(doc, indent=1))
                Path(f"{base}.png").write_bytes(encode_png(f.rgb))
                with open(f"{base}_depth.pkl", "wb") as fh:
                    pickle.dump(depth, fh, protocol=2)
                write_exr(Path(f"{base}_seg.exr"), mask)
        rels = [
            [GID["bowl"], GID["support_table"], 6, "standing on"],
            [GID["tablespoon"], GID["support_table"], 7, "lying on"],
        ] + (
            [[GID["tablespoon"], GID["bowl"], 2, "right"], [GID["bowl"], GID["tablespoon"], 1, "left"]]
            if state == "initial"
            else [
                [GID["tablespoon"], GID["bowl"], 3, "front"],
                [GID["tablespoon"], GID["bowl"], 5, "close by"],
            ]
        )
        graphs[name] = {
            "scene_id": name,
            "relationships": rels,
            "objects": {str(GID[c]): c for c in ("bowl", "tablespoon", "support_table")},
        }
        (raw / f"{name}_scene_graph.json").write_text(json.dumps(graphs[name], indent=1))
    (HERE / "relationships_train.json").write_text(json.dumps({"scenes": list(graphs.values())}, indent=1))
    (HERE / "obj_boxes_train.json").write_text(json.dumps(boxes, indent=1))
    (HERE / "train_scenes.txt").write_text("\n".join(STATES.values()) + "\n")
    from sgbot.base import vocab

    (HERE / "classes.txt").write_text("\n".join(vocab.CLASSES) + "\n")
    (HERE / "relationships.txt").write_text("\n".join(vocab.RELATIONS) + "\n")
    truth = {s: {c: poses()[s][c].tolist() for c in ("bowl", "tablespoon")} for s in STATES}
    (HERE / "truth.json").write_text(json.dumps({"scale": SCALE, "mesh_frame_poses": truth}, indent=1))


if __name__ == "__main__":
    main()
