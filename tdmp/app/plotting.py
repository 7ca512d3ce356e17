"""Paper-style figures: obstacles, demonstrations and generated movements in the plane."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed or assumed

import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..geometry.shapes import Circle, Ellipse  # noqa: E402

__all__ = ["draw_generated", "draw_obstacles", "draw_paths", "save_figure"]


def draw_obstacles(ax, obstacles, **style) -> None:
    """Draw circles and ellipses as grey patches."""
    style = {"facecolor": "0.75", "edgecolor": "0.4", "alpha": 0.8, "zorder": 1} | style
    for obstacle in obstacles:
        if isinstance(obstacle, Circle):
            patch = mpatches.Circle(obstacle.center, obstacle.radius, **style)
        elif isinstance(obstacle, Ellipse):
            patch = mpatches.Ellipse(obstacle.center, 2 * obstacle.radii[0],
                                     2 * obstacle.radii[1], angle=np.degrees(obstacle.angle),
                                     **style)
        else:
            continue
        ax.add_patch(patch)


def draw_paths(ax, paths, *, color, label=None, linestyle="-", linewidth=1.2,
               endpoints=True) -> None:
    """Draw (n, T, 2) planar paths, with start (blue) and end (red) dots."""
    paths = np.asarray(paths)
    for i, path in enumerate(paths):
        ax.plot(path[:, 0], path[:, 1], linestyle, color=color, linewidth=linewidth,
                label=label if i == 0 else None, zorder=2)
    if endpoints and len(paths):
        ax.plot(paths[:, 0, 0], paths[:, 0, 1], "o", color="tab:blue", markersize=4, zorder=3)
        ax.plot(paths[:, -1, 0], paths[:, -1, 1], "o", color="tab:red", markersize=4, zorder=3)


def draw_generated(ax, generated, *, color, label) -> None:
    """Draw generated movements dashed, the ones that enter an obstacle again in black."""
    draw_paths(ax, generated.task_trajectories, color=color, linestyle="--", linewidth=1.6,
               label=label)
    collide = generated.min_clearance < 0
    if np.any(collide):
        draw_paths(ax, generated.task_trajectories[collide], color="k", linewidth=2.0,
                   label="colliding", endpoints=False)


def save_figure(fig, path):
    """Save atomically (a temporary name, then a rename), close the figure and return
    ``path``."""
    from ..util.io import atomic_write

    atomic_write(path, lambda handle: fig.savefig(handle, format="png", dpi=120,
                                                  bbox_inches="tight"))
    plt.close(fig)
    return path
