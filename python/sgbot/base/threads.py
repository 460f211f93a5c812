"""torch's intra-op thread count for one block: :class:`torch_threads`.

The small models of the evaluation (the imagination networks, the StructFormer baseline) run
fastest on one thread; more threads on a busy machine are much slower.  The count is set for the
block and the previous one restored after, so a caller's own setting survives.
"""

from __future__ import annotations

from typing import Any

from sgbot.base.checks import as_int_or_none

__all__ = ["torch_threads"]


class torch_threads:
    """``with torch_threads(n):`` runs the block with ``torch.set_num_threads(n)`` and restores the
    previous count after; ``n=None`` leaves the count as it is (and does not import torch).

    Raises:
        ValueError: ``n`` is not an int >= 1 or None (checked at construction).
    """

    def __init__(self, n: int | None, *, name: str = "num_threads") -> None:
        self.n = as_int_or_none(n, name, minimum=1)
        self.before: int | None = None

    def __enter__(self) -> torch_threads:
        if self.n is not None:
            import torch  # deferred: loads torch, only where a model runs

            self.before = torch.get_num_threads()
            if self.before != self.n:
                torch.set_num_threads(self.n)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.n is not None and self.before is not None and self.before != self.n:
            import torch  # deferred: loads torch (already loaded by __enter__)

            torch.set_num_threads(self.before)
