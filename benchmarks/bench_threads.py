"""sgbot.match on 1 and 2 threads, timed by itself, for a few refine_top values.

Cases: the benchmark's 48 (``make_cases(6, seed=0)``) and 48 others (``seed=1``). Each case is timed on
1 and 2 threads in turn, ``--rounds`` times (default 3), so a slow spell of the machine hits both counts
alike. Prints one JSON line per (case set, refine_top): the mean over cases of each case's fastest time
(``ms_*``) and of its mean time (``mean_ms_*``) per thread count, their ratios, and the success rate (ADD-S
< 1 cm; the same for both thread counts, as results do not depend on it). Then, per case set, the same cases
through ``match_batch`` (one whole match per thread, nothing shared: the machine's own 2-thread ceiling),
time per match, fastest and mean of the rounds. ``--busy`` repeats everything with
``python -c "while True: pass"`` occupying a core (read the mean there: the fastest of a few tries picks
the moments the scheduler happened to leave a core free).

    python benchmarks/bench_threads.py                 # refine_top 3 (the default) and 4
    python benchmarks/bench_threads.py --top 3 --busy
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

import sgbot
from sgbot.sim.synthetic import add_s, make_cases


def measure(sets, args, machine: str) -> None:
    for name, cases in sets.items():
        for top in args.top:
            times = np.zeros((2, len(cases), args.rounds))
            errors = []
            for r in range(args.rounds):
                for i, c in enumerate(cases):
                    for k, threads in enumerate((1, 2)):
                        t0 = time.perf_counter()
                        res = sgbot.match(c.P, c.Q, num_threads=threads, refine_top=top)
                        times[k, i, r] = time.perf_counter() - t0
                        if r == 0 and k == 0:
                            errors.append(add_s(res.T, c.T_true, c.model))
            best = times.min(axis=2).mean(axis=1) * 1e3
            mean = times.mean(axis=2).mean(axis=1) * 1e3
            row = {
                "machine": machine,
                "cases": name,
                "refine_top": top,
                "ms_1_thread": round(float(best[0]), 2),
                "ms_2_thread": round(float(best[1]), 2),
                "speedup": round(float(best[0] / best[1]), 2),
                "mean_ms_1_thread": round(float(mean[0]), 2),
                "mean_ms_2_thread": round(float(mean[1]), 2),
                "mean_speedup": round(float(mean[0] / mean[1]), 2),
                "success": round(float(np.mean(np.array(errors) < 0.01)), 3),
            }
            print(json.dumps(row), flush=True)
        # The ceiling for this machine: independent matches, one per thread (match_batch), need no
        # sharing at all, so their 2-thread gain is what the two cores give to any work.
        times = np.zeros((2, args.rounds))
        Ps, Qs = [c.P for c in cases], [c.Q for c in cases]
        for r in range(args.rounds):
            for k, threads in enumerate((1, 2)):
                t0 = time.perf_counter()
                sgbot.match_batch(Ps, Qs, num_threads=threads)
                times[k, r] = (time.perf_counter() - t0) / len(cases)
        best, mean = times.min(axis=1) * 1e3, times.mean(axis=1) * 1e3
        print(
            json.dumps(
                {
                    "machine": machine,
                    "cases": name,
                    "match_batch_ms_1_thread": round(float(best[0]), 2),
                    "match_batch_ms_2_thread": round(float(best[1]), 2),
                    "batch_speedup": round(float(best[0] / best[1]), 2),
                    "mean_batch_speedup": round(float(mean[0] / mean[1]), 2),
                }
            ),
            flush=True,
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--top", type=int, nargs="*", default=[3, 4], help="refine_top values")
    ap.add_argument("--rounds", type=int, default=3, help="timings per case and thread count")
    ap.add_argument("--busy", action="store_true", help="also measure with a busy loop on one core")
    args = ap.parse_args()
    sets = {"bench (seed 0)": make_cases(6, seed=0), "other (seed 1)": make_cases(6, seed=1)}
    measure(sets, args, "idle")
    if args.busy:
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            time.sleep(0.5)
            measure(sets, args, "other core busy")
        finally:
            hog.kill()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
