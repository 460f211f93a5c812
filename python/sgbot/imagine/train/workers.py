"""Training stages side by side: :class:`Runner` runs one stage in the main process while another
trains in a spawned worker process (``workers=2`` of :func:`sgbot.imagine.train.recipe.run_recipe`).

A worker returns the stage's summary, not its model: the model is on disk in the stage's
checkpoint, which the recipe loads when a later stage needs it.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import torch

from sgbot.imagine.train.training import train_atlas, train_graph

__all__ = ["Runner", "summary_of"]


def summary_of(res: Any) -> dict[str, Any]:
    """The JSON summary of a :class:`~sgbot.imagine.train.loop.TrainResult`."""
    return {"path": str(res.path), "steps_run": res.steps_run, "seconds": round(res.seconds, 1), **res.extra}


def _train(name: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """Train stage ``name`` (``"atlas"``: an auto-encoder, else a graph model) and summarise it."""
    return summary_of((train_atlas if name == "atlas" else train_graph)(**kwargs))


def _child(name: str, kwargs: dict[str, Any], threads: int) -> dict[str, Any]:
    """A training stage in a worker process (returns the summary, not the model)."""
    torch.set_num_threads(threads)  # the worker's own count, for its whole life
    return _train(name, kwargs)


class _Done:
    """A result computed already (``workers == 1``), with the ``result()`` of a future."""

    def __init__(self, value: dict[str, Any]) -> None:
        self.value = value

    def result(self) -> dict[str, Any]:
        return self.value


class Runner:
    """Runs one job in the main process while (``workers=2``) another runs in a worker process."""

    def __init__(self, workers: int, threads: int) -> None:
        self.workers, self.threads = workers, threads
        self.pool: Any = None

    def __enter__(self) -> Runner:
        if self.workers > 1:
            self.pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def side(self, name: str, kwargs: dict[str, Any]) -> Any:
        """Start training stage ``name`` ("atlas" or "graph" function) beside the main process
        (or run it now when ``workers == 1``); returns something with ``.result()``."""
        if self.pool is None:
            return _Done(_train(name, kwargs))
        return self.pool.submit(_child, name, dict(kwargs, position=1), self.threads)
