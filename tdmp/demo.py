"""``tdmp demo``: the singular-obstacle scenario, demonstrations against their DMPs."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .io import ensure_directory
from .problem import load_problem
from .scenarios import scenario_path

__all__ = ["run_demo"]


def path_length(paths: np.ndarray) -> np.ndarray:
    """Length of each (..., T, d) path."""
    return np.linalg.norm(np.diff(paths, axis=-2), axis=-1).sum(axis=-1)


def run_demo(out: Path) -> dict:
    """Imitate the shipped singular-obstacle demonstrations and write ``out/demo.png``.

    Returns
    -------
    dict
        Per-demonstration reproduction error relative to path length and clearances.
    """
    import matplotlib.pyplot as plt

    from .plotting import draw_obstacles, draw_paths, save_figure

    ensure_directory(out)
    problem = load_problem(scenario_path("singular_obstacle"))
    demos, task = problem.demos, problem.task
    started = time.perf_counter()
    weights = problem.demo_weights()
    reproduced = problem.dmp.rollout(weights, demos.trajectories[:, 0], demos.trajectories[:, -1],
                                     demos.times)
    seconds = time.perf_counter() - started
    error = np.abs(reproduced - demos.trajectories).max(axis=(1, 2)) / path_length(
        demos.trajectories)
    clearance = task.min_clearance(demos.queries, reproduced)

    print(f"singular-obstacle scenario: {demos.n_demos} demonstrations, {demos.times.size} "
          f"samples, DMP with {problem.dmp.n_basis} basis functions")
    print(f"{'query':>8} {'max error / path length':>24} {'min clearance':>14}")
    for q, e, c in zip(demos.queries[:, 0], error, clearance):
        print(f"{q:8.2f} {e:24.2e} {c:14.3f}")
    print(f"imitation + rollout of all demonstrations: {seconds * 1e3:.1f} ms")

    fig, ax = plt.subplots(figsize=(5, 5))
    draw_obstacles(ax, task.obstacles_for(demos.queries[0]))
    draw_paths(ax, demos.trajectories, color="tab:red", label="demonstrations", linewidth=2.5)
    draw_paths(ax, reproduced, color="k", label="DMP reproductions", linestyle="--",
               endpoints=False)
    ax.set_aspect("equal")
    ax.set_title("Singular obstacle: demonstrations and their DMPs")
    ax.legend(loc="lower left", fontsize=8)
    figure = out / "demo.png"
    save_figure(fig, figure)
    print(f"wrote {figure}")
    return {"relative_error": error, "min_clearance": clearance}
