"""The package version, and the source tree's git description for provenance records."""

from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["__version__", "code_version"]

__version__ = "0.1.0"


def code_version() -> str:
    """``__version__`` plus ``git describe --always --dirty`` of the source tree when it is a git
    checkout (``"0.1.0+fdf7ae3-dirty"``), else the version alone."""
    version = __version__
    root = Path(__file__).resolve().parents[3]  # python/sgbot/base/version.py -> the repository
    if (root / ".git").exists():
        try:
            out = subprocess.run(
                ["git", "-C", str(root), "describe", "--always", "--dirty"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
            )
            if out.returncode == 0 and out.stdout.strip():
                version += "+" + out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    return version
