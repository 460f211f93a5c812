"""Argument conversion shared by every stage: friendly inputs in, strict arrays and numbers out,
loud errors that name the argument.

A value of the wrong type raises :class:`ArgumentTypeError`, which is both a ``TypeError`` and a
``ValueError`` (so code that reports bad input as a ``ValueError`` -- the command line, the
settings dataclasses -- treats it like any other bad value); a value out of range raises a
``ValueError``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "ArgumentTypeError",
    "as_points",
    "as_matrix",
    "as_rigid",
    "as_threads",
    "as_positive",
    "as_int",
    "as_int_or_none",
]


class ArgumentTypeError(TypeError, ValueError):
    """An argument of the wrong type (a ``TypeError`` that is also a ``ValueError``)."""


def as_points(value: Any, name: str, *, min_points: int = 0) -> np.ndarray:
    """Returns ``value`` as a C-contiguous float64 (N, 3) array, copying only when needed.

    Any real dtype and memory layout is accepted; booleans, complex numbers, objects and strings are
    rejected with a TypeError, wrong shapes and non-finite values with a ValueError naming ``name``.
    """
    try:
        array = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise TypeError(f"{name} must be an (N, 3) array of floats: {exc}") from None
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name} must hold real numbers (float or int), got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {array.shape}")
    if array.shape[0] < min_points:
        raise ValueError(f"{name} must hold at least {min_points} point(s), got {array.shape[0]}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all():
        bad = int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])
        raise ValueError(f"{name} must be finite; point {bad} has a NaN or infinite coordinate")
    return array


def as_matrix(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A finite float64 C-contiguous array of exactly ``shape``."""
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name} must hold real numbers, got dtype {array.dtype}")
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def as_rigid(value: Any, name: str) -> np.ndarray:
    """A 4x4 rigid transform (rotation block orthonormal with det +1, last row 0 0 0 1)."""
    T = as_matrix(value, name, (4, 4))
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{name} must have last row [0, 0, 0, 1], got {T[3].tolist()}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(
            f"{name} must be a rigid transform: its 3x3 block must be a rotation (orthonormal, det +1)"
        )
    return T


def as_threads(value: Any, name: str = "num_threads") -> int:
    """A thread count: an int >= 0 (0 means every hardware thread)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ArgumentTypeError(f"{name} must be an int >= 0 (0 = all hardware threads), got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0 (0 = all hardware threads), got {value}")
    return int(value)


def as_positive(value: Any, name: str, *, allow_inf: bool = False, allow_zero: bool = False) -> float:
    """A positive finite float (or +inf when allowed)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    ok = (number >= 0.0 if allow_zero else number > 0.0) and (
        np.isfinite(number) or (allow_inf and number > 0)
    )
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}{'' if allow_inf else ' and finite'}, got {value!r}")
    return number


def as_int(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An int (numpy integers too, never a bool) in ``[minimum, maximum]`` (each bound optional).

    The message is the same for a wrong type and for a value out of range, e.g.
    ``"scenes: expected an int >= 1, got 0"`` or ``"view: expected an int in [0, 3], got 4"``.

    Raises:
        ArgumentTypeError: for a value that is not an int.
        ValueError: for an int out of range.
    """
    return _checked_int(value, name, minimum, maximum, or_none=False)


def as_int_or_none(
    value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None
) -> int | None:
    """``None``, or :func:`as_int` of ``value``; the message says so (``"expected an int >= 0 or None"``)."""
    if value is None:
        return None
    return _checked_int(value, name, minimum, maximum, or_none=True)


def _checked_int(value: Any, name: str, minimum: int | None, maximum: int | None, *, or_none: bool) -> int:
    wrong_type = isinstance(value, bool) or not isinstance(value, (int, np.integer))
    if not wrong_type and (minimum is None or value >= minimum) and (maximum is None or value <= maximum):
        return int(value)
    if minimum is not None and maximum is not None:
        expected = f"an int in [{minimum}, {maximum}]"
    elif minimum is not None:
        expected = f"an int >= {minimum}"
    elif maximum is not None:
        expected = f"an int <= {maximum}"
    else:
        expected = "an int"
    error = ArgumentTypeError if wrong_type else ValueError
    raise error(f"{name}: expected {expected}{' or None' if or_none else ''}, got {value!r}")
