"""Stable hashes: seeds derived from names and numbers, and digests of JSON values.

Both are pure functions of their arguments (no process salt), so a seed or a data hash is the
same on every run and every machine.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

__all__ = ["stable_seed", "hash_json"]


def stable_seed(*parts: Any) -> int:
    """A 63-bit seed from strings and ints (stable across runs and machines)."""
    h = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def hash_json(value: Any) -> str:
    """sha256 hex digest of a JSON-serialisable value (sorted keys, compact)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
