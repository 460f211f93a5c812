"""What one process keeps between the scenes it evaluates: :class:`EvaluationContext`.

Loading a learned goal source (the imagination networks, the StructFormer checkpoint) and opening
a dataset take far longer than using them, so a process does each once and keeps the result in
a context that is passed along explicitly: :func:`~sgbot.evaluation.evaluate.run_evaluation`
makes one per run, checks every method with it and evaluates its local scenes with it.  Sent to a
worker process or a Ray task (pickled with the per-scene function), a context arrives as that
worker's own (:func:`worker_context`) and what the driver holds stays in the driver, so each
worker, too, loads each model once however many scenes it evaluates.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from sgbot.data.dataset import load_dataset

__all__ = ["EvaluationContext", "worker_context"]


class EvaluationContext:
    """The goal sources and datasets one process keeps (module docstring).

    Attributes:
        sources: loaded goal sources by key (e.g. ``("imaginer", method, weights)``).
        datasets: opened datasets by absolute folder.
    """

    def __init__(self) -> None:
        self.sources: dict[tuple[Any, ...], Any] = {}
        self.datasets: dict[str, Any] = {}

    def source(self, key: tuple[Any, ...], make: Callable[[], Any]) -> Any:
        """The goal source kept under ``key``, made by ``make()`` the first time."""
        if key not in self.sources:
            self.sources[key] = make()
        return self.sources[key]

    def dataset(self, data: str | os.PathLike[str]) -> Any:
        """The dataset in folder ``data`` (:func:`sgbot.data.load_dataset`), opened once."""
        key = os.path.abspath(data)
        if key not in self.datasets:
            self.datasets[key] = load_dataset(data)
        return self.datasets[key]

    def __reduce__(self) -> tuple[Callable[[], EvaluationContext], tuple[()]]:
        return worker_context, ()  # what it holds stays here: the receiving process has its own


_WORKER: EvaluationContext | None = None


def worker_context() -> EvaluationContext:
    """This process's own context: what a pickled context becomes in a worker, and what the
    functions that take a context use when given none."""
    global _WORKER
    if _WORKER is None:
        _WORKER = EvaluationContext()
    return _WORKER
