"""Generation as Ray tasks (the optional ``ray`` extra): identical bytes to the local run.
Skipped when Ray is not installed."""

from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from sgbot.data import generate_dataset  # noqa: E402
from sgbot.data.generate import GenerationConfig  # noqa: E402

CFG = GenerationConfig(seed=9, scenes=2, test=1, width=48, height=36, views=1, instances=3, points=64)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_ray_tasks_give_the_local_bytes(tmp_path):
    local = tmp_path / "local"
    generate_dataset(local, CFG, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        s = generate_dataset(tmp_path / "ray", CFG, progress=False, use_ray=True)
    finally:
        ray.shutdown()
    assert s.complete and s.generated == 2
    assert tree(tmp_path / "ray") == tree(local)
