"""Whether two movements pass the obstacles the same way, in any dimension and for an arm.

Definition (homotopy by interpolation). Two movements ``x_a``, ``x_b`` (DMP-space
trajectories at queries ``q_a``, ``q_b``) pass the obstacles the same way when their
straight-line blend

    x_s(t) = (1 - s) x_a(t) + s x_b(t),   at the query q_s = (1 - s) q_a + s q_b,

keeps out of the *core* of every obstacle of ``q_s`` for every fraction ``s`` of
:data:`BLEND_FRACTIONS`: its signed distance (for an arm, the whole body's: the task's
constraint rows) never goes below ``-CORE_FRACTION * depth``, ``depth`` being the obstacle's
inradius (:attr:`tdmp.geometry.shapes.Obstacle.depth`).

Why the blend: the DMP is affine in its weights, start and goal, so a model that moves
continuously from one sample to its neighbour generates close to this blend between them;
if the blend runs through an obstacle, no continuous model can serve both without one of
its movements doing so. Why the core and not the surface: two movements hugging a convex
obstacle on one side cut its edge by a little when blended (the chord of an arc: a few
percent of its depth for neighbouring samples), whereas two movements on opposite sides
sweep the obstacle's whole cross-section between them. In the plane this is exact: the two
paths and the segments joining their starts and their goals form a loop around the
obstacle, and the blend covers every point the loop winds around, the deepest included, so
the blend reaches ``-depth``. In space a post or a pillar is passed the same way (the loop
winds around its axis); for a sphere, movements on opposite sides blend through its middle
too, although they could be deformed into one another over it: that is the point, a model
blending them would not go over it.

Movements that come closer than a given clearance (default: touch) are *through* an
obstacle: on neither side, linked to nothing.

:func:`passing_graph` links every sample to its nearest neighbours in query space (and
along the minimum spanning tree, so that clusters separated by a gap stay linked) and keeps
the links whose blend stays clear, then tests the nearest pair of samples of every two
components the same way (a bridge) until no bridge holds: its connected components are the
groups of samples one continuous model can serve. Model switching starts from them
(``init="sides"``) and makes new models only of linked samples; the task-oriented fit
refuses demonstrations that fall into more than one component.

In the plane, :func:`passing_sides` names the side (left or right of the direction of
travel) a movement passes each obstacle on, and :func:`demonstration_sides` collects the
demonstrations' queries by side (the task fit's check that one model can serve them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..util.validation import TdmpError, format_point

__all__ = ["BLEND_FRACTIONS", "CORE_FRACTION", "PassingGraph", "blend_crossings",
           "demonstration_sides", "neighbour_links", "passing_graph", "passing_sides"]

#: The blend fractions s tested between two movements (the ends are the movements).
BLEND_FRACTIONS = np.linspace(0.0, 1.0, 17)[1:-1]
#: How deep (as a fraction of an obstacle's inradius) a blend may cut before it counts as
#: passing through the obstacle.
CORE_FRACTION = 0.5


def blend_crossings(task, queries_a, queries_b, trajectories_a, trajectories_b) -> np.ndarray:
    """The obstacle each pair's blend crosses first (module docstring), or -1.

    Parameters
    ----------
    task : tdmp.Task
    queries_a, queries_b : ndarray, shape (n, k)
    trajectories_a, trajectories_b : ndarray, shape (n, T, d)
        In DMP space (joint space for an arm).

    Returns
    -------
    ndarray of int, shape (n,)
        Index of the crossed obstacle (in the blended query's obstacle list), -1 if the blend
        stays out of every core.
    """
    queries_a, queries_b = np.atleast_2d(queries_a), np.atleast_2d(queries_b)
    trajectories_a = np.asarray(trajectories_a, dtype=float)
    trajectories_b = np.asarray(trajectories_b, dtype=float)
    n = len(queries_a)
    crossed = np.full(n, -1, dtype=int)
    if n == 0 or not task.has_obstacles:
        return crossed
    s = BLEND_FRACTIONS[:, None, None, None]
    # (S, n, T, d) and (S, n, k)
    blends = (1.0 - s) * trajectories_a[None] + s * trajectories_b[None]
    blend_queries = (1.0 - s[..., 0]) * queries_a[None] + s[..., 0] * queries_b[None]
    if not callable(task.obstacles):
        obstacles = task.obstacles
        rows = task.constraint_rows(queries_a[0])
        values = rows.values(blends)[..., :len(obstacles), :].min(axis=-1)   # (S, n, G)
        limits = -CORE_FRACTION * np.array([o.depth for o in obstacles])
        below = values < limits
        hit = below.any(axis=0)                                                # (n, G)
        return np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1)
    for i in range(n):
        for si in range(len(BLEND_FRACTIONS)):
            q = blend_queries[si, i]
            obstacles = task.obstacles_for(q)
            if not obstacles:
                continue
            values = task.constraint_rows(q).values(blends[si, i])[:len(obstacles)].min(
                axis=-1)
            below = values < -CORE_FRACTION * np.array([o.depth for o in obstacles])
            if below.any():
                crossed[i] = int(np.argmax(below))
                break
    return crossed


def neighbour_links(z: np.ndarray, neighbours: int) -> np.ndarray:
    """Pairs (i < j) of each point's ``neighbours`` nearest points and of the minimum
    spanning tree of ``z`` (normalised queries): shape (L, 2), sorted.

    The tree's edges join clusters on either side of a gap, which nearest neighbours alone
    leave apart (and the gap would split a model).
    """
    from scipy.sparse.csgraph import minimum_spanning_tree

    m = len(z)
    if m < 2:
        return np.zeros((0, 2), dtype=int)
    n_links = min(neighbours, m - 1)
    distances = np.linalg.norm(z[:, None] - z[None], axis=2)
    np.fill_diagonal(distances, np.inf)
    # stable argsort: equal distances (a regular grid) link by index, on any CPU
    pairs = {tuple(sorted((i, int(j)))) for i in range(m)
             for j in np.argsort(distances[i], kind="stable")[:n_links]}
    # Zero distances (duplicate queries) would read as "no edge": a tiny one.
    graph = np.where(np.isfinite(distances), np.maximum(distances, 1e-300), 0.0)
    tree = minimum_spanning_tree(graph).tocoo()
    pairs |= {tuple(sorted((int(i), int(j)))) for i, j in zip(tree.row, tree.col)}
    return np.array(sorted(pairs), dtype=int).reshape(-1, 2)


@dataclass
class PassingGraph:
    """The samples linked by :func:`passing_graph`.

    Attributes
    ----------
    links : ndarray of int, shape (L, 2)
        The neighbour pairs tested (between samples that are not through an obstacle).
    crossed : ndarray of int, shape (L,)
        Per link, the obstacle its blend crosses, or -1 (the link is kept).
    through : ndarray of bool, shape (M,)
        Samples closer to an obstacle than the clearance asked for (linked to nothing).
    adjacency : ndarray of bool, shape (M, M)
        The kept links, symmetric.
    labels : ndarray of int, shape (M,)
        Connected component of each sample (0..C-1 in order of first sample), -1 through.
    """

    links: np.ndarray
    crossed: np.ndarray
    through: np.ndarray
    adjacency: np.ndarray
    labels: np.ndarray

    @property
    def n_components(self) -> int:
        return int(self.labels.max()) + 1 if np.any(self.labels >= 0) else 0

    def describe_split(self, queries) -> str:
        """The first crossing link between two components, in words (for error messages)."""
        for (i, j), o in zip(self.links, self.crossed):
            if o >= 0 and self.labels[i] != self.labels[j]:
                return (f"the movements at queries {format_point(queries[i])} and "
                        f"{format_point(queries[j])} pass obstacle {o} different ways (their "
                        f"blend runs through it)")
        return "the samples fall into separate groups"


def passing_graph(task, queries, trajectories, *, neighbours: int | None = None,
                  clearance: float = 0.0) -> PassingGraph:
    """Neighbour graph of the samples that pass the obstacles the same way (module docstring).

    Parameters
    ----------
    task : tdmp.Task
    queries : ndarray, shape (M, k)
    trajectories : ndarray, shape (M, T, d)
        The samples' movements, in DMP space.
    neighbours : int, optional
        Nearest neighbours linked per sample (default 2 per query dimension), in queries
        normalised by ``task.query_bounds``.
    clearance : float
        A movement closer than this to an obstacle is through it.
    """
    queries = np.atleast_2d(np.asarray(queries, dtype=float))
    trajectories = np.asarray(trajectories, dtype=float)
    m, k = queries.shape
    if trajectories.shape[0] != m:
        raise TdmpError(f"passing graph: {m} queries but {trajectories.shape[0]} movements")
    through = (task.min_clearance(queries, trajectories) < clearance
               if task.has_obstacles else np.zeros(m, dtype=bool))
    clear = np.flatnonzero(~through)
    bounds = np.asarray(task.query_bounds, dtype=float)
    z = (queries - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
    links = clear[neighbour_links(z[clear], neighbours or 2 * k)]
    crossed = blend_crossings(task, queries[links[:, 0]], queries[links[:, 1]],
                              trajectories[links[:, 0]], trajectories[links[:, 1]])
    adjacency = np.zeros((m, m), dtype=bool)
    kept = links[crossed < 0]
    adjacency[kept[:, 0], kept[:, 1]] = True
    adjacency |= adjacency.T
    labels = _components(adjacency, clear)
    # Bridges: the nearest pair of samples of two components, tested like a link. Nearest
    # neighbours and the spanning tree can leave two clusters of one side unlinked when the
    # tree's edge between them runs to the other side, and the side would become two
    # components (and model switching two models for it).
    tried = {tuple(pair) for pair in links.tolist()}
    while True:
        bridges = []
        for a in range(labels.max() + 1):
            for b in range(a + 1, labels.max() + 1):
                in_a, in_b = np.flatnonzero(labels == a), np.flatnonzero(labels == b)
                gaps = np.linalg.norm(z[in_a][:, None] - z[in_b][None], axis=2)
                i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
                pair = tuple(sorted((int(in_a[i]), int(in_b[j]))))
                if pair not in tried:
                    bridges.append(pair)
        if not bridges:
            break
        bridges = np.array(bridges, dtype=int)
        tried |= {tuple(pair) for pair in bridges.tolist()}
        result = blend_crossings(task, queries[bridges[:, 0]], queries[bridges[:, 1]],
                                 trajectories[bridges[:, 0]], trajectories[bridges[:, 1]])
        links = np.concatenate([links, bridges])
        crossed = np.concatenate([crossed, result])
        joined = bridges[result < 0]
        if joined.size == 0:
            break
        adjacency[joined[:, 0], joined[:, 1]] = adjacency[joined[:, 1], joined[:, 0]] = True
        labels = _components(adjacency, clear)
    return PassingGraph(links=links, crossed=crossed, through=through, adjacency=adjacency,
                        labels=labels)


def _components(adjacency: np.ndarray, members: np.ndarray) -> np.ndarray:
    """Connected components of ``members`` (0..C-1 in order of first sample; -1 others)."""
    from scipy.sparse.csgraph import connected_components

    labels = np.full(len(adjacency), -1, dtype=int)
    if members.size:
        # scipy numbers the components in the order of their first node
        _, labels[members] = connected_components(adjacency[np.ix_(members, members)],
                                                  directed=False)
    return labels


def passing_sides(task, queries, paths, clearance: float = 0.0) -> list[tuple]:
    """On which side each task-space path passes each obstacle.

    The side is the sign of the cross product of the path's direction and the vector to the
    obstacle's center at the closest approach: ``"right"`` when the obstacle is on the left
    of the direction of travel (the movement passes on the obstacle's right); ``"through"``
    where the path comes closer than ``clearance`` (on neither side); ``None`` where the
    closest approach is the path's first or last sample (the obstacle lies behind its start
    or beyond its goal: no side to take) and for obstacles without a ``center``. In a 3-D
    workspace (a serial arm) a path has no left and right of an obstacle: every entry is
    ``None``.

    Returns
    -------
    list of tuple
        Per path, one entry per obstacle of its query.
    """
    signatures = []
    for q, path in zip(queries, paths):
        sides = []
        if task.workspace_dim != 2:
            signatures.append((None,) * len(task.obstacles_for(q)))
            continue
        for obstacle in task.obstacles_for(q):
            center = getattr(obstacle, "center", None)
            distance = obstacle.signed_distance(path)
            t = int(np.argmin(distance))
            if distance[t] < clearance:
                sides.append("through")
                continue
            if center is None or t in (0, len(path) - 1):
                sides.append(None)
                continue
            sides.append("right" if _passes_right(path, t, center) else "left")
        signatures.append(tuple(sides))
    return signatures


def _passes_right(path: np.ndarray, t: int, center) -> bool:
    """Whether the obstacle's center is on the left of the path's direction at sample t."""
    direction = path[min(t + 1, len(path) - 1)] - path[max(t - 1, 0)]
    to_center = np.asarray(center, dtype=float) - path[t]
    return bool(direction[0] * to_center[1] - direction[1] * to_center[0] > 0)


def demonstration_sides(problem, clearance: float = 0.0) -> dict[int, dict]:
    """The queries of the demonstrations passing each obstacle on its left and its right.

    Demonstrations closer than ``clearance`` to an obstacle are not counted (see
    :func:`passing_sides`).

    Returns
    -------
    dict
        obstacle index -> ``{"left": [queries], "right": [queries]}``.
    """
    task = problem.task
    queries = problem.demos.queries
    paths = task.to_task_space(problem.demos.trajectories)
    found: dict[int, dict] = {}
    for q, sides in zip(queries, passing_sides(task, queries, paths, clearance)):
        for oi, side in enumerate(sides):
            if side in ("left", "right"):
                found.setdefault(oi, {"left": [], "right": []})[side].append(
                    np.asarray(q, dtype=float))
    return found
