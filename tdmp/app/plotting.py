"""Paper-style figures: obstacles, demonstrations and generated movements, in the plane and in
3-D."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed or assumed

import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..geometry.shapes import Box, Capsule, Circle, Ellipse, Sphere  # noqa: E402

__all__ = ["draw_generated", "draw_obstacles", "draw_obstacles_3d", "draw_paths", "outline",
           "save_figure"]


def outline(obstacle, n: int = 64) -> np.ndarray:
    """The boundary of a planar rectangle (:class:`Box`) or :class:`Capsule` as a closed
    polygon (n_points, 2)."""
    if isinstance(obstacle, Box):
        h = np.asarray(obstacle.half_extents)
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * h
        axes = np.eye(2) if obstacle._axes is None else np.array(obstacle._axes)
        return corners @ axes.T + obstacle.center
    start, end = np.asarray(obstacle.start), np.asarray(obstacle.end)
    direction = (end - start) / np.linalg.norm(end - start)
    heading = np.arctan2(direction[1], direction[0])
    half = np.linspace(-np.pi / 2, np.pi / 2, n // 2)
    arc = np.stack([np.cos(half + heading), np.sin(half + heading)], axis=1)
    polygon = np.concatenate([end + obstacle.radius * arc, start - obstacle.radius * arc])
    return np.vstack([polygon, polygon[:1]])


def draw_obstacles(ax, obstacles, **style) -> None:
    """Draw planar obstacles (circles, ellipses, rectangles, capsules) as grey patches."""
    style = {"facecolor": "0.75", "edgecolor": "0.4", "alpha": 0.8, "zorder": 1} | style
    for obstacle in obstacles:
        if isinstance(obstacle, Circle):
            patch = mpatches.Circle(obstacle.center, obstacle.radius, **style)
        elif isinstance(obstacle, Ellipse):
            patch = mpatches.Ellipse(obstacle.center, 2 * obstacle.radii[0],
                                     2 * obstacle.radii[1], angle=np.degrees(obstacle.angle),
                                     **style)
        elif isinstance(obstacle, (Box, Capsule)) and obstacle.dim == 2:
            patch = mpatches.Polygon(outline(obstacle), closed=True, **style)
        else:
            continue
        ax.add_patch(patch)


def _unit_sphere(n: int = 16):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
    return np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)


def draw_obstacles_3d(ax, obstacles, color: str = "0.6", alpha: float = 0.35) -> None:
    """Draw 3-D obstacles on a ``projection="3d"`` axis: spheres and capsules as surfaces,
    boxes by their 12 edges and faces."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    for obstacle in obstacles:
        if isinstance(obstacle, Sphere):
            x, y, z = _unit_sphere()
            c, r = obstacle.center, obstacle.radius
            ax.plot_surface(c[0] + r * x, c[1] + r * y, c[2] + r * z, color=color, alpha=alpha,
                            linewidth=0)
        elif isinstance(obstacle, Box) and obstacle.dim == 3:
            signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
            axes = np.eye(3) if obstacle._axes is None else np.array(obstacle._axes)
            corners = (signs * np.asarray(obstacle.half_extents)) @ axes.T + obstacle.center
            faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                     [1, 3, 7, 5]]
            ax.add_collection3d(Poly3DCollection([corners[f] for f in faces], color=color,
                                                 alpha=alpha, edgecolor="0.3"))
        elif isinstance(obstacle, Capsule) and obstacle.dim == 3:
            start, end, r = np.asarray(obstacle.start), np.asarray(obstacle.end), obstacle.radius
            axis = (end - start) / np.linalg.norm(end - start)
            side = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
            side /= np.linalg.norm(side)
            other = np.cross(axis, side)
            angle, along = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, 1, 2))
            ring = np.cos(angle)[..., None] * side + np.sin(angle)[..., None] * other
            tube = start + along[..., None] * (end - start) + r * ring
            ax.plot_surface(*np.moveaxis(tube, -1, 0), color=color, alpha=alpha, linewidth=0)
            for cap in (start, end):
                x, y, z = _unit_sphere()
                ax.plot_surface(cap[0] + r * x, cap[1] + r * y, cap[2] + r * z, color=color,
                                alpha=alpha, linewidth=0)


def draw_paths(ax, paths, *, color, label=None, linestyle="-", linewidth=1.2,
               endpoints=True) -> None:
    """Draw (n, T, 2) planar paths, or (n, T, 3) ones on a 3-D axis, with start (blue) and
    end (red) dots."""
    paths = np.asarray(paths)
    coords = range(paths.shape[-1]) if paths.ndim == 3 else range(2)
    for i, path in enumerate(paths):
        ax.plot(*(path[:, j] for j in coords), linestyle, color=color, linewidth=linewidth,
                label=label if i == 0 else None, zorder=2)
    if endpoints and len(paths):
        ax.plot(*(paths[:, 0, j] for j in coords), "o", color="tab:blue", markersize=4,
                zorder=3)
        ax.plot(*(paths[:, -1, j] for j in coords), "o", color="tab:red", markersize=4,
                zorder=3)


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


def draw_orientations(ax, poses, *, samples: int = 6, length: float = 0.08,
                      color: str = "k", label=None) -> None:
    """Draw the z axis of a pose's frame (a cup's up direction, a tool's approach) as a short
    segment at ``samples`` points along each (n, T, 7) pose path on a 3-D axis."""
    from ..geometry.quaternion import rotation_matrix

    poses = np.asarray(poses)
    every = np.linspace(0, poses.shape[1] - 1, samples).round().astype(int)
    points = poses[:, every, :3].reshape(-1, 3)
    axes = rotation_matrix(poses[:, every, 3:].reshape(-1, 4))[..., :, 2] * length
    for i, (p, a) in enumerate(zip(points, axes)):
        ax.plot(*np.stack([p, p + a], axis=1), color=color, linewidth=1.0,
                label=label if i == 0 else None)
