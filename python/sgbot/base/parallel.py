"""One Ray task per job, driven from this process: the driver shared by dataset generation
(:func:`sgbot.data.build.generate_dataset`) and the benchmark loop
(:func:`sgbot.evaluation.runner.run_benchmark`).

:func:`ray_map` starts (or joins) Ray, keeps at most two tasks per CPU of the cluster in flight (so
that the results held in memory stay bounded), hands each result to a callback in this process as
soon as it arrives, and shuts down a Ray it started itself.  Ray is optional (``pip install
'sgbot[ray]'``); without it the call is a ``ValueError`` that says so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["ray_map"]

Done = Callable[[tuple[Any, ...], Any, "Exception | None"], None]


def _ray(needed_by: str) -> Any:
    try:
        import ray  # deferred: an optional dependency, and heavy
    except ImportError:
        raise ValueError(
            f"ray: {needed_by} needs Ray (pip install 'sgbot[ray]' or pip install ray)"
        ) from None
    return ray


def ray_map(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    done: Done,
    *,
    address: str | None = None,
    needed_by: str = "running on Ray",
) -> None:
    """Run ``fn(*args)`` as one Ray task per ``args`` of ``calls``, in this order of submission.

    Args:
        fn: a module-level function (Ray pickles it by reference).
        calls: the argument tuples, one per task.
        done: called here, in the order the tasks finish, with ``(args, result, None)``, or with
            ``(args, None, exc)`` when the task raised or its worker died; an exception ``done``
            raises ends the run (Ray is shut down if this call started it).
        address: the cluster to join when Ray is not initialised yet (e.g. ``"auto"``); ``None``
            starts or joins a local Ray.
        needed_by: what needs Ray, for the message when it is not installed.
    """
    ray = _ray(needed_by)
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "ignore_reinit_error": True,
        }
        if address:
            kwargs["address"] = address
        ray.init(**kwargs)
        started = True
    try:
        task = ray.remote(fn)
        limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))  # bound the results held in memory
        queue, pending = list(calls), {}
        while queue or pending:
            while queue and len(pending) < limit:
                args = queue.pop(0)
                pending[task.remote(*args)] = args
            ready, _ = ray.wait(list(pending), num_returns=1)
            args = pending.pop(ready[0])
            error: Exception | None = None
            try:
                result = ray.get(ready[0])
            except Exception as exc:  # the task raised, or its worker died
                result, error = None, exc
            done(args, result, error)
    finally:
        if started:
            ray.shutdown()
