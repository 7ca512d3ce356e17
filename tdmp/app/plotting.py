"""Paper-style figures: obstacles, demonstrations and generated movements, in the plane and in
3-D, and the figure of ``tdmp plot`` (:func:`plot_problem`).

Drawing helpers (``draw_*``) put one kind of thing on an axis; the experiments' figures and
:func:`plot_problem` are made of them, so that an obstacle, a path or an arm looks the same
in every figure of tdmp.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed or assumed

import matplotlib.patches as mpatches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..geometry.ellipse import Ellipse
from ..geometry.shapes import Box, Capsule, Circle, Sphere

__all__ = ["FIGURE_FORMATS", "LEGEND_FONTSIZE", "MODEL_MARKERS", "TITLE_FONTSIZE", "draw_arm",
           "draw_generated", "draw_obstacles", "draw_obstacles_3d", "draw_paths", "equal_aspect",
           "face_view", "outline", "plot_problem", "same_limits", "save_figure"]

#: Font sizes of legends and panel titles: legible at the figures' printed size (the
#: demo's legends at 6 pt were not).
LEGEND_FONTSIZE = 8.5
TITLE_FONTSIZE = 10

#: File suffixes :func:`save_figure` writes, and matplotlib's name of each format.
FIGURE_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}


def outline(obstacle, n: int = 64) -> np.ndarray:
    """The boundary of a planar rectangle (:class:`Box`) or :class:`Capsule` as a closed
    polygon (n_points, 2)."""
    if isinstance(obstacle, Box):
        h = np.asarray(obstacle.half_extents)
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * h
        axes = np.eye(2) if obstacle.rotation_axes is None else np.array(obstacle.rotation_axes)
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
            axes = np.eye(3) if obstacle.rotation_axes is None else np.array(obstacle.rotation_axes)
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


def draw_arm(ax, arm, joints, *, color: str = "tab:orange", label=None,
             linewidth: float = 2.0) -> None:
    """Draw an arm at one configuration ``joints``: its links as a polyline through the
    joints (a :class:`tdmp.PlanarArm` in the plane, a :class:`tdmp.SerialArm` on a 3-D
    axis: the positions of its chain's frames)."""
    if hasattr(arm, "frames"):
        points = arm.frames(joints)[1]
    else:
        points = arm.joint_positions(joints)
    ax.plot(*np.asarray(points).T, color=color, marker="o", markersize=2.5,
            linewidth=linewidth, label=label, zorder=4)


def equal_aspect(ax, points=None) -> None:
    """Equal scales on every axis: a planar axis by matplotlib; a 3-D one by the extent of
    ``points`` (..., 3), or without them by the axis' limits (what is drawn)."""
    if getattr(ax, "name", "") != "3d":
        ax.set_aspect("equal")
        return
    if points is None:
        extent = np.array([np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()),
                           np.ptp(ax.get_zlim3d())])
    else:
        extent = np.ptp(np.asarray(points).reshape(-1, 3), axis=0)
    ax.set_box_aspect(extent + 1e-9)


def face_view(ax, points) -> None:
    """Look at a 3-D axis from the side the movements ``points`` (..., 3) spread across:
    along the normal of the plane they lie closest to (their smallest principal direction),
    from above, tilted to between 20 and 55 degrees of elevation so that depth stays
    visible. Which side of an obstacle a movement passes is then seen, not hidden behind
    it."""
    flat = np.asarray(points, dtype=float).reshape(-1, 3)
    normal = np.linalg.svd(flat - flat.mean(axis=0), full_matrices=False)[2][-1]
    if normal[2] < 0:
        normal = -normal
    elevation = float(np.clip(np.degrees(np.arcsin(min(normal[2], 1.0))), 20.0, 55.0))
    azimuth = (float(np.degrees(np.arctan2(normal[1], normal[0])))
               if np.hypot(normal[0], normal[1]) > 1e-6 else -60.0)
    ax.view_init(elev=elevation, azim=azimuth)


def same_limits(axes) -> None:
    """The same limits on every axis of ``axes`` (the union of what each shows), so that
    panels side by side compare at a glance."""
    names = ("x", "y", "z") if getattr(axes[0], "name", "") == "3d" else ("x", "y")
    for name in names:
        limits = np.array([getattr(ax, f"get_{name}lim")() for ax in axes])
        for ax in axes:
            getattr(ax, f"set_{name}lim")(limits[:, 0].min(), limits[:, 1].max())


def save_figure(fig, path):
    """Save atomically (a temporary name, then a rename) in the format of the path's suffix
    (:data:`FIGURE_FORMATS`, PNG for any other), close the figure and return ``path``."""
    from pathlib import Path

    from ..util.io import atomic_write

    kind = FIGURE_FORMATS.get(Path(path).suffix.lower(), "png")
    try:
        atomic_write(path, lambda handle: fig.savefig(handle, format=kind, dpi=120,
                                                      bbox_inches="tight"))
    finally:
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


#: End markers that tell model switching's local models apart in :func:`plot_problem`.
MODEL_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Panels of a 2-D query at most (one per value of its second component); beyond, three.
MAX_PANELS = 4


def _panels(task, demo_queries, queries) -> list[tuple]:
    """How :func:`plot_problem` splits a figure: per panel (title, which demonstrations,
    which queries, the query whose obstacles are drawn).

    A 2-D query gets a panel per value of its second component (the paper's Figs. 4 and 5:
    one obstacle size a panel), at most :data:`MAX_PANELS` (else the lowest, middle and
    highest value); a panel shows the queries at its value and the demonstrations at the
    value of theirs nearest it (said in the title where it differs). Any other query: one
    panel, the obstacles at the middle of ``query_bounds``.
    """
    bounds = task.query_bounds
    middle = bounds.mean(axis=1)
    shown = demo_queries if queries is None else queries
    if task.query_dim != 2:
        title = "" if task.query_dim == 1 or not callable(task.obstacles) else \
            "obstacles at the middle of the query bounds"
        return [(title, np.ones(len(demo_queries), bool), np.ones(len(shown), bool), middle)]
    span = float(bounds[1, 1] - bounds[1, 0]) or 1.0
    tolerance = 1e-9 * span
    values = []
    for v in np.sort(shown[:, 1]):
        if not values or v - values[-1] > tolerance:
            values.append(float(v))
    if len(values) > MAX_PANELS:
        values = [values[0], values[len(values) // 2], values[-1]]
    panels = []
    for v in values:
        nearest = demo_queries[np.argmin(np.abs(demo_queries[:, 1] - v)), 1]
        title = f"q1 = {v:.4g}"
        if abs(nearest - v) > tolerance:
            title += f" (demonstrations at q1 = {nearest:.4g})"
        panels.append((title, np.abs(demo_queries[:, 1] - nearest) <= tolerance,
                       np.abs(shown[:, 1] - v) <= tolerance, np.array([middle[0], v])))
    return panels


def _movement_style(clearance: float, required: float, cmap, norm) -> dict:
    """A movement's line: red and dashed if it collides, dotted if it comes within the
    required clearance, solid otherwise; coloured by its clearance."""
    if clearance < 0:
        return {"color": "tab:red", "linestyle": "--", "linewidth": 1.8, "zorder": 3}
    color = cmap(norm(clearance)) if np.isfinite(clearance) else "tab:blue"
    return {"color": color, "linestyle": ":" if clearance < required else "-",
            "linewidth": 1.4, "zorder": 2}


def plot_problem(problem, model=None, queries=None, *, name: str = "problem"):
    """The figure of ``tdmp plot``: a problem's obstacles and demonstrations and, with a
    fitted ``model``, its movements over ``queries``.

    Movements are coloured by their minimum clearance (a colormap and its colorbar, the
    task's required clearance marked on it), those that collide red and dashed, those
    within the required clearance dotted; model switching's local models are told apart
    by the marker at each movement's end, the demonstrations it left out as outliers
    dash-dotted. A 2-D query gets one panel per value of its second
    component (see :func:`_panels`); a 3-D task space (a point in space, a serial arm's
    tip) 3-D axes. With an arm, the arm is drawn at the start and at the ends of the
    first and last movement of each panel.

    Parameters
    ----------
    problem : tdmp.Problem
    model : tdmp.Generaliser, optional
        Fitted or loaded (``tdmp.load_model``); checked against ``problem``.
    queries : array_like, shape (n, k), optional
        Required with a model.
    name : str
        The figure's title (the problem file's name, say).

    Returns
    -------
    fig : matplotlib.figure.Figure
    summary : dict
        ``panels`` and ``drawn`` (the queries drawn: a 2-D query's values between the
        panels' are not) and, with a model, ``movements``, ``collisions`` and
        ``below_clearance`` over every query.
    """
    from matplotlib import cm, colors

    from ..problem.definition import Problem
    from ..util.validation import TdmpError

    if not isinstance(problem, Problem):
        raise TdmpError(f"plot_problem: expected a tdmp.Problem, got {type(problem).__name__}")
    task = problem.task
    generated = None
    if model is not None:
        if queries is None:
            raise TdmpError("plot_problem: a model needs queries to draw its movements at")
        generated = model.generate(queries, problem=problem)
        queries = generated.queries
    panels = _panels(task, problem.demos.queries, queries)
    n = len(panels)
    fig = plt.figure(figsize=(4.8 * n + (1.0 if generated is not None else 0.0), 5.4))
    axes = [fig.add_subplot(1, n, i + 1,
                            **({"projection": "3d"} if task.workspace_dim == 3 else {}))
            for i in range(n)]
    finite = (generated.min_clearance[np.isfinite(generated.min_clearance)]
              if generated is not None else np.zeros(0))
    colours = {"cmap": plt.get_cmap("viridis"), "norm": colors.Normalize(
        0.0, max(float(finite.max()) if finite.size else 0.0, 2.0 * task.clearance, 1e-9))}
    try:
        drawn = sum(_draw_panel(ax, panel, problem, model, generated, colours)
                    for ax, panel in zip(axes, panels))
    except BaseException:   # a user's obstacles function that raises, say: no figure left open
        plt.close(fig)
        raise
    same_limits(axes)
    for ax in axes:
        equal_aspect(ax)
        if task.workspace_dim == 3:
            shown = (generated.task_trajectories if generated is not None
                     else task.to_task_space(problem.demos.trajectories))
            face_view(ax, shown)
    what = f"{problem.demos.n_demos} demonstrations"
    if generated is not None:
        what += f", {model.method} over {len(queries)} queries"
        if finite.size:
            bar = fig.colorbar(cm.ScalarMappable(**colours), ax=axes, shrink=0.8, pad=0.05)
            bar.set_label(f"minimum clearance (required {task.clearance:g})", fontsize=9)
            bar.ax.axhline(task.clearance, color="k", linewidth=1.5)
            bar.ax.tick_params(labelsize=8)
    fig.suptitle(f"{name}: {what}", fontsize=11)
    summary = {"panels": n, "drawn": drawn}
    if generated is not None:
        summary |= {"movements": len(queries),
                    "collisions": int(np.sum(generated.min_clearance < 0)),
                    "below_clearance": int(np.sum(generated.min_clearance < task.clearance))}
    return fig, summary


def _draw_panel(ax, panel, problem, model, generated, colours) -> int:
    """One panel of :func:`plot_problem` with its legend below it; returns the number of
    the model's movements drawn."""
    import matplotlib.lines as mlines

    title, demo_mask, query_mask, obstacle_query = panel
    task, arm = problem.task, problem.task.task_space
    required = task.clearance
    (draw_obstacles_3d if task.workspace_dim == 3 else draw_obstacles)(
        ax, task.obstacles_for(obstacle_query))
    # model switching's outliers: the demonstrations no local model took
    labels = getattr(model, "labels_", None)
    outlier = (np.asarray(labels) < 0 if labels is not None
               and len(labels) == problem.demos.n_demos else np.zeros(len(demo_mask), bool))
    paths = task.to_task_space(problem.demos.trajectories)
    draw_paths(ax, paths[demo_mask & ~outlier], color="0.45", linewidth=0.9, endpoints=False)
    handles = [mlines.Line2D([], [], color="0.45", linewidth=0.9,
                             label=f"demonstrations ({int(np.sum(demo_mask & ~outlier))})")]
    if np.any(demo_mask & outlier):
        draw_paths(ax, paths[demo_mask & outlier], color="k", linestyle="-.", linewidth=1.2,
                   endpoints=False)
        handles.append(mlines.Line2D([], [], color="k", linestyle="-.", linewidth=1.2,
                                     label=f"outliers, in no local model "
                                           f"({int(np.sum(demo_mask & outlier))})"))
    ends = problem.demos.trajectories[demo_mask][[0, -1], -1] if demo_mask.any() else []
    index = np.flatnonzero(query_mask) if generated is not None else np.zeros(0, int)
    several = generated is not None and len(getattr(model, "models_", ())) > 1
    for i in index:
        path = generated.task_trajectories[i]
        style = _movement_style(generated.min_clearance[i], required, **colours)
        ax.plot(*path.T, **style)
        if several:
            ax.plot(*path[-1][:, None], linestyle="", color=style["color"],
                    marker=MODEL_MARKERS[generated.model_index[i] % len(MODEL_MARKERS)],
                    markeredgecolor="k", markersize=6, zorder=5)
    if index.size:
        clearance = generated.min_clearance[index]
        collide = int(np.sum(clearance < 0))
        close = int(np.sum((clearance >= 0) & (clearance < required)))
        handles.append(mlines.Line2D([], [], color=colours["cmap"](0.7), linewidth=1.4,
                                     label=f"{model.method} movements ({index.size})"))
        if collide:
            handles.append(mlines.Line2D([], [], color="tab:red", linestyle="--",
                                         linewidth=1.8, label=f"colliding ({collide})"))
        if close:
            handles.append(mlines.Line2D([], [], color="k", linestyle=":", linewidth=1.4,
                                         label=f"within the clearance {required:g} ({close})"))
        for m in np.unique(generated.model_index[index]) if several else ():
            handles.append(mlines.Line2D(
                [], [], marker=MODEL_MARKERS[m % len(MODEL_MARKERS)], color="0.6",
                markeredgecolor="k", linestyle="",
                label=f"local model {m} ({int(np.sum(generated.model_index[index] == m))})"))
        ends = generated.trajectories[index[[0, -1]], -1]
        if problem.is_pose:   # the orientation along the movements: the frame's z axis
            extent = np.ptp(generated.task_trajectories[index].reshape(-1, 3), axis=0).max()
            draw_orientations(ax, generated.trajectories[index], length=0.08 * extent,
                              color="0.25")
            handles.append(mlines.Line2D([], [], color="0.25", linewidth=1.0,
                                         label="orientation (the frame's z axis)"))
    if arm is not None and len(ends):
        draw_arm(ax, arm, problem.demos.trajectories[0, 0], color="0.2", linewidth=1.5)
        for pose in ends:
            draw_arm(ax, arm, pose)
        handles += [mlines.Line2D([], [], color="tab:orange", marker="o", markersize=2.5,
                                  linewidth=2.0, label="arm at two movements' ends"),
                    mlines.Line2D([], [], color="0.2", marker="o", markersize=2.5,
                                  linewidth=1.5, label="arm at the start")]
    ax.set_title(title, fontsize=TITLE_FONTSIZE)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if task.workspace_dim == 3:
        ax.set_zlabel("z")
    ax.tick_params(labelsize=8)
    ax.locator_params(nbins=5)    # an equal-aspect 3-D box can be narrow: fewer, legible ticks
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08),
              fontsize=LEGEND_FONTSIZE + 0.5, frameon=False)
    return int(index.size)
