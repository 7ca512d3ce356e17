"""Benchmark: one sweep with 1 and 2 local worker processes (and a 2-worker Dask cluster).

The sweep: LWR and one task-oriented model on the boundary, irregular and several-obstacles
scenarios, seeds 0-3 (24 tasks), 201 test queries each. Local times include starting the
worker processes (about 1.4 s for one, 2 s for two); the Dask cluster is started before the
clock starts. Each run writes a
fresh results directory; reported are the wall times and their ratio, measured in one run.

Usage::

    python scripts/bench_sweep.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from distributed import LocalCluster

from tdmp.app.sweep import load_sweep, run_sweep

SWEEP = """
[sweep]
problems = ["boundary", "irregular", "several_obstacles"]
methods = ["lwr", "task"]
seeds = [0, 1, 2, 3]
grid = 201
"""


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sweep.toml"
        path.write_text(SWEEP)
        tasks = load_sweep(path)
        times = {}
        for workers in (1, 2):
            started = time.perf_counter()
            run_sweep(tasks, Path(tmp) / f"local{workers}", workers=workers, progress=False)
            times[f"{workers} local"] = time.perf_counter() - started
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            started = time.perf_counter()
            run_sweep(tasks, Path(tmp) / "dask", scheduler=cluster.scheduler_address,
                      progress=False)
            times["2 dask"] = time.perf_counter() - started
    print(f"{len(tasks)} tasks: " + ", ".join(f"{k} worker(s) {v:.1f} s" for k, v in times.items())
          + f"; 1 / 2 local = {times['1 local'] / times['2 local']:.2f}")


if __name__ == "__main__":
    main()
