"""sgbot.match on 1 and 2 threads for a few refine_top values, timed by itself (best of 3 passes).

Cases: the benchmark's 48 (``make_cases(6, seed=0)``) and 48 others (``seed=1``). Prints one JSON line per
(case set, refine_top): mean time per match on 1 and 2 threads, their ratio and the success rate
(ADD-S < 1 cm; the same for both thread counts, as results do not depend on it).

    python benchmarks/bench_threads.py            # refine_top 3 and 4
    python benchmarks/bench_threads.py 2 3 4 6
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

import sgbot
from sgbot.synthetic import add_s, make_cases


def main(argv: list[str]) -> int:
    tops = [int(x) for x in argv] or [3, 4]
    sets = {"bench (seed 0)": make_cases(6, seed=0), "other (seed 1)": make_cases(6, seed=1)}
    for name, cases in sets.items():
        for top in tops:
            row: dict[str, object] = {"cases": name, "refine_top": top}
            for threads in (1, 2):
                best = np.inf
                for _ in range(3):
                    seconds, errors = [], []
                    for c in cases:
                        t0 = time.perf_counter()
                        r = sgbot.match(c.P, c.Q, num_threads=threads, refine_top=top)
                        seconds.append(time.perf_counter() - t0)
                        errors.append(add_s(r.T, c.T_true, c.model))
                    best = min(best, float(np.mean(seconds)))
                row[f"ms_{threads}_thread"] = round(best * 1e3, 2)
                row["success"] = round(float(np.mean(np.array(errors) < 0.01)), 3)
            row["speedup"] = round(row["ms_1_thread"] / row["ms_2_thread"], 2)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
