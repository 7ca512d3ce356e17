"""Benchmark: batched DMP rollouts and imitation.

Compares, in one process:

* tdmp's batched rollout of 1000 movements x 1000 steps (2-D, 25 basis functions),
* the bare numpy product that the affine rollout reduces to (weights @ basis map), and
* movement_primitives 0.9.1 (``DMP.configure`` + ``open_loop``, RK4 in Cython) looping over
  the same rollouts, if it is installed (``pip install movement_primitives==0.9.1
  pytransform3d``); otherwise that row is skipped with a message.

Also times imitation of one 1000-step demonstration (map cached, and cold).

Usage::

    python scripts/bench_rollout.py [--mp-count 1000] [--repeats 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import tdmp


def median_times(functions: dict, repeats: int) -> dict:
    """Median wall time of each function over ``repeats`` rounds, the functions interleaved
    within each round so that load on the shared machine hits them alike."""
    samples = {name: [] for name in functions}
    for _ in range(repeats + 1):
        for name, function in functions.items():
            started = time.perf_counter()
            function()
            samples[name].append(time.perf_counter() - started)
    return {name: float(np.median(times[1:])) for name, times in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--basis", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--mp-count", type=int, default=1000,
                        help="movement_primitives rollouts to time (the rest is extrapolated; "
                             "0 skips it)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    n, steps, basis, d = args.rollouts, args.steps, args.basis, 2
    times = np.linspace(0.0, 1.0, steps)
    dmp = tdmp.DMP(n_basis=basis)
    weights = rng.normal(size=(n, d, basis)) * 50
    start, goal = rng.normal(size=(n, d)), rng.normal(size=(n, d))

    started = time.perf_counter()
    rollout_map = dmp.rollout_map(times)
    # the first build of the process pays for any lazy import (scipy.signal until issue 31);
    # then a new DMP builds its map from scratch each time
    results = {"map_build_first_s": time.perf_counter() - started}
    results |= median_times({"map_build_s": lambda: tdmp.DMP(n_basis=basis).rollout_map(times)},
                            args.repeats)
    matrix = np.ascontiguousarray(rollout_map.basis[0])  # the best case for BLAS
    flat = weights.reshape(n * d, basis)

    results |= median_times({
        "numpy_product_s": lambda: flat @ matrix.T,
        "tdmp_rollout_s": lambda: dmp.rollout(weights, start, goal, times),
        "tdmp_rollout_contiguous_s":
            lambda: np.ascontiguousarray(dmp.rollout(weights, start, goal, times)),
    }, args.repeats)

    demo = np.stack([times, np.sin(np.pi * times)], axis=1)
    results |= median_times({
        "imitate_warm_s": lambda: dmp.imitate(times, demo),
        "imitate_cold_s": lambda: tdmp.DMP(n_basis=basis).imitate(times, demo),
    }, args.repeats)

    try:
        from movement_primitives.dmp import DMP as MPDMP
    except ImportError:
        MPDMP = None
        print("movement_primitives not installed: skipping its row "
              "(pip install movement_primitives==0.9.1 pytransform3d)")
    if MPDMP is not None and args.mp_count > 0:
        import importlib.metadata

        results["movement_primitives_version"] = importlib.metadata.version(
            "movement_primitives")
        mp = MPDMP(n_dims=d, execution_time=1.0, dt=1.0 / (steps - 1), n_weights_per_dim=basis)
        count = min(args.mp_count, n)
        started = time.perf_counter()
        for i in range(count):
            mp.set_weights(weights[i].ravel())
            mp.configure(start_y=start[i], goal_y=goal[i])
            mp.open_loop()
        elapsed = time.perf_counter() - started
        results["movement_primitives_timed_rollouts"] = count
        results["movement_primitives_s"] = elapsed * n / count

    print(f"{n} rollouts x {steps} steps, {d}-D, {basis} basis functions")
    rows = [("rollout map build, first in the process", "map_build_first_s"),
            ("rollout map build (once per times/settings)", "map_build_s"),
            ("bare numpy product", "numpy_product_s"),
            ("tdmp.DMP.rollout", "tdmp_rollout_s"),
            ("tdmp.DMP.rollout, made contiguous", "tdmp_rollout_contiguous_s")]
    for label, key in rows:
        print(f"  {label:<44}{results[key] * 1e3:9.2f} ms")
    print(f"  tdmp rollout / bare numpy product: "
          f"{results['tdmp_rollout_s'] / results['numpy_product_s']:.2f}")
    if "movement_primitives_s" in results:
        ratio = results["movement_primitives_s"] / results["tdmp_rollout_s"]
        print(f"  movement_primitives {results['movement_primitives_version']} loop "
              f"({results['movement_primitives_timed_rollouts']} timed)  "
              f"{results['movement_primitives_s']:9.2f} s    (tdmp {ratio:,.0f}x faster)")
    print(f"imitation of one {steps}-step demo: {results['imitate_warm_s'] * 1e6:.0f} us "
          f"(map cached), {results['imitate_cold_s'] * 1e3:.2f} ms (cold, map built)")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=2)


if __name__ == "__main__":
    main()
