"""Benchmark: ``tdmp fit --method switching`` end to end (a fresh process per run).

Scenarios: the singular obstacle (Figs. 1, 6; target under 5 s) and the 2-D query with the
outlier demonstration (Figs. 4, 5; target under 30 s). Each run is a new Python process
running the command line, so the time includes importing tdmp, CasADi and OSQP; the model
file's ``fit_seconds`` gives the split (refinement, EM, final task models with the
domain-wide check).

Usage::

    python scripts/bench_switching.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import tdmp


def run(name: str, out: Path) -> tuple[float, dict]:
    command = [sys.executable, "-m", "tdmp", "fit", str(tdmp.scenarios.scenario_path(name)),
               "--method", "switching", "--out", str(out)]
    started = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    with np.load(out) as data:
        meta = json.loads(str(data["meta"]))
    return seconds, meta["fitted"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name, target in (("singular_obstacle", 5.0), ("ellipse_outlier", 30.0)):
            times, fitted = [], None
            for _ in range(args.repeats):
                seconds, fitted = run(name, Path(tmp) / "model.npz")
                times.append(seconds)
            split = ", ".join(f"{k} {v:.2f} s" for k, v in fitted["fit_seconds"].items())
            print(f"{name}: end to end {np.median(times):.2f} s (median of {args.repeats}, "
                  f"min {min(times):.2f}, max {max(times):.2f}; target {target:g} s); "
                  f"{fitted['n_models']} model(s); in the fit: {split}")


if __name__ == "__main__":
    main()
