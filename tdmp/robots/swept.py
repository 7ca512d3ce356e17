"""An arm's clearance between two sampled configurations: a lower bound on the swept motion.

Between samples a joint-space movement is the straight line ``q(t) = q_a + t (q_b - q_a)``,
t in [0, 1] (what a joint-position controller interpolates, and what the contract measures
for a DMP in joint space). Every collision point of the arm (a :class:`tdmp.SerialArm`'s
sphere centers, a :class:`tdmp.PlanarArm`'s end effector) then moves along a curve, not a
straight line. Two bounds on how far that curve comes to a convex obstacle, with the arm's
lever arms (:meth:`tdmp.SerialArm.lever_arms`): ``|d c / d q_j| <= first_j`` and
``|d^2 c / d q_i d q_j| <= 2 r_max(i, j)`` (the second derivative of a point moved by revolute
joints is a sum of double cross products with the vector from the later joint's axis):

* **Lipschitz** (cheap, for every segment): the signed distance along the curve changes by at
  most ``L = sum_j first_j |dq_j|`` over the segment, so its minimum is at least
  ``(d_a + d_b - L) / 2``.
* **Chord and curvature** (tight, where that is not enough): the curve is within
  ``delta = max|c''| / 8 <= (2 / 8) sum_j r_j u_j (2 S_j - u_j)`` of the chord between its
  ends (u = |dq|, S_j = u_0 + ... + u_j), the linear interpolation's error; the chord's exact
  distance (:mod:`tdmp.geometry.polyline`) less ``delta`` bounds the curve's. Halving the
  segment quarters ``delta``: segments are halved (the kinematics at the middle) until
  ``delta`` is below :data:`TOLERANCE` times the arm's scale or the bound clears what
  matters.

Only segments whose cheap bound is below what matters are bounded tightly: the path's
smallest sample distance (the minimum cannot be above it), or a ``care`` threshold the caller
gives (a fit's clearance band), whichever is larger. Everywhere the result is a lower bound on
the distance of the swept collision points (spheres minus their radii); where it is tight it
is within the tolerance of it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..geometry.polyline import segment_profile
from ..geometry.shapes import Obstacle

__all__ = ["MAX_HALVINGS", "TOLERANCE", "sphere_lever_arms", "swept_clearance_profile"]

#: How tight the bound is made, relative to the arm's scale (its largest lever arm).
TOLERANCE = 1e-6
#: Halvings of a segment at most (each quarters the curvature term).
MAX_HALVINGS = 10


def _distances(points: np.ndarray, radii: np.ndarray, obstacles: Sequence[Obstacle]):
    """Per collision point, the smallest signed distance to the obstacles minus its radius:
    points (..., P, dim) -> (..., P)."""
    out = np.full(points.shape[:-1], np.inf)
    for obstacle in obstacles:
        np.minimum(out, obstacle.signed_distance(points), out=out)
    return out - radii


def _chord_bounds(levers, radii, qa, qb, pa, pb, da, db, obstacles, threshold):
    """Lower bounds (C,) on the swept distance of segments (qa, qb) with collision points
    pa, pb (C, P, dim) at distances da, db (C, P) (their radii taken off), the largest
    curvature term of the points bounded by their chords (C,; 0 where none needed it), and
    where along the segment (C,; a fraction in [0, 1]) the nearest point's bound is
    attained (its chord's nearest point, within the curvature term of the curve's; a
    Lipschitz bound's, at the point's nearer end).

    A point whose Lipschitz bound already clears ``threshold`` (C,) keeps it; only the others
    (the few near an obstacle) get the chord and curvature bound."""
    first, second = levers
    u = np.abs(qb - qa)                                                     # (C, n)
    lipschitz = 0.5 * (da + db - u @ first.T)                               # (C, P)
    bounds = lipschitz.copy()
    delta = np.zeros_like(lipschitz)
    # where along the segment: a Lipschitz bound's at the point's nearer end
    at = (db < da).astype(float)
    rows, points = np.nonzero(lipschitz < threshold[:, None])
    if rows.size:
        chords = np.stack([pa[rows, points], pb[rows, points]], axis=1)      # (K, 2, dim)
        chord = np.full(len(rows), np.inf)
        chord_at = np.zeros(len(rows))
        for obstacle in obstacles:
            value, fraction = segment_profile(obstacle, chords, positions=True)
            nearer = value[:, 0] < chord
            chord[nearer], chord_at[nearer] = value[nearer, 0], fraction[nearer, 0]
        cumulative = np.cumsum(u, axis=1)
        curvature = 0.25 * np.einsum("kj,kj->k", second[points],
                                     (u * (2.0 * cumulative - u))[rows])
        tight = chord - radii[points] - curvature
        better = tight > lipschitz[rows, points]
        bounds[rows, points] = np.where(better, tight, lipschitz[rows, points])
        at[rows[better], points[better]] = chord_at[better]
        delta[rows, points] = curvature
    nearest = bounds.argmin(axis=1)
    every = np.arange(len(bounds))
    return bounds[every, nearest], delta.max(axis=1), at[every, nearest]


def _tight_bounds(arm, levers, radii, qa, qb, pa, pb, da, db, obstacles, threshold,
                  tolerance):
    """The chord-and-curvature bound of segments (C,), their parts halved while a part's
    bound stays below ``threshold`` (C,) with a curvature term above ``tolerance``: the
    smallest bound of the parts, and where along the segment (C,; a fraction in [0, 1]) it
    is attained (:func:`_chord_bounds`' place in the part with the smallest bound)."""
    ids = np.arange(len(qa))
    low, width = np.zeros(len(qa)), np.ones(len(qa))
    found_ids, found_bounds, found_at = [], [], []
    for halvings in range(MAX_HALVINGS + 1):
        bound, delta, fraction = _chord_bounds(levers, radii, qa, qb, pa, pb, da, db,
                                               obstacles, threshold[ids])
        final = (bound >= threshold[ids]) | (delta <= tolerance) | (halvings == MAX_HALVINGS)
        at = low + width * fraction
        found_ids.append(ids[final])
        found_bounds.append(bound[final])
        found_at.append(at[final])
        again = ~final
        if not np.any(again):
            break
        ids, qa, qb, pa, pb, da, db, low, width = (
            x[again] for x in (ids, qa, qb, pa, pb, da, db, low, width))
        qm = 0.5 * (qa + qb)
        pm = arm.collision_points(qm)
        dm = _distances(pm, radii, obstacles)
        ids = np.concatenate([ids, ids])
        qa, qb = np.concatenate([qa, qm]), np.concatenate([qm, qb])
        pa, pb = np.concatenate([pa, pm]), np.concatenate([pm, pb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
        width = 0.5 * width
        low = np.concatenate([low, low + width])
        width = np.concatenate([width, width])
    ids, bounds, at = (np.concatenate(x) for x in (found_ids, found_bounds, found_at))
    # per segment its smallest part's bound (ties: the earliest part along the segment)
    order = np.lexsort((at, bounds, ids))
    first = np.ones(len(order), dtype=bool)
    first[1:] = ids[order][1:] != ids[order][:-1]
    chosen = order[first]
    result = np.full(len(threshold), np.inf)
    where = np.zeros(len(threshold))
    result[ids[chosen]] = bounds[chosen]
    where[ids[chosen]] = at[chosen]
    return result, where


def swept_clearance_profile(arm, configurations, obstacle_lists, *, shared: bool = True,
                            care: float | None = None, positions: bool = False):
    """Lower bounds on an arm's clearance near every sample of joint-space movements, the
    motion between samples included (module docstring).

    Parameters
    ----------
    arm : tdmp.SerialArm or tdmp.PlanarArm
    configurations : ndarray, shape (B, T, n_joints)
    obstacle_lists : sequence of Obstacle, or one sequence per movement (``shared=False``)
    shared : bool
        Whether ``obstacle_lists`` is one list for every movement.
    care : float, optional
        Values below this are made tight on every segment (default: only near each
        movement's smallest sample distance).
    positions : bool
        Also return where each value is attained.

    Returns
    -------
    profile : ndarray, shape (B, T)
        Per sample k: a lower bound on the distance over the segment from sample k to
        sample k + 1, both ends included (the last sample: its own distance); +inf without
        obstacles.
    where : ndarray, shape (B, T)
        Only with ``positions``: fractional sample positions in [k, k + 1] of each value
        (k where the sample's own distance is the value; between samples, where a tight
        bound's part is, within the tolerance's halvings of the segment; a loose bound's
        segment, its end nearer an obstacle).
    """
    configurations = np.asarray(configurations, dtype=float)
    n_batch, n_t, _ = configurations.shape
    radii = np.asarray(arm.collision_radii, dtype=float)
    lists = [list(obstacle_lists)] * n_batch if shared else [list(o) for o in obstacle_lists]
    profile = np.full((n_batch, n_t), np.inf)
    where = np.broadcast_to(np.arange(n_t, dtype=float), (n_batch, n_t)).copy()
    if not any(lists) or not radii.size:
        return (profile, where) if positions else profile
    levers = arm.lever_arms()
    tolerance = TOLERANCE * max(float(levers[0].max(initial=0.0)), 1e-300)
    groups: dict = {}
    for b, obstacles in enumerate(lists):
        if obstacles:
            groups.setdefault(tuple(obstacles), []).append(b)
    for obstacles, rows in groups.items():
        rows = np.asarray(rows)
        q = configurations[rows]
        points = arm.collision_points(q)                                   # (R, T, P, dim)
        sample = _distances(points, radii, obstacles)                       # (R, T, P)
        values = sample.min(axis=2)
        if n_t > 1:
            speed = np.einsum("rtj,pj->rtp", np.abs(np.diff(q, axis=1)), levers[0])
            segments = ((sample[:, :-1] + sample[:, 1:] - speed) / 2.0).min(axis=2)
            # a loose bound's segment: its end nearer an obstacle
            at = (np.arange(n_t - 1, dtype=float)
                  + (values[:, 1:] < values[:, :-1]).astype(float))
            floor = values.min(axis=1) if care is None else np.maximum(values.min(axis=1), care)
            threshold = np.broadcast_to(floor[:, None], segments.shape)
            r, k = np.nonzero(segments < threshold)
            if r.size:
                tight, fraction = _tight_bounds(
                    arm, levers, radii, q[r, k], q[r, k + 1], points[r, k], points[r, k + 1],
                    sample[r, k], sample[r, k + 1], obstacles, threshold[r, k], tolerance)
                better = tight > segments[r, k]
                segments[r, k] = np.maximum(segments[r, k], tight)
                at[r[better], k[better]] = k[better] + fraction[better]
            dips = segments < values[:, :-1]
            values[:, :-1] = np.where(dips, segments, values[:, :-1])
            where[rows, :-1] = np.where(dips, at, where[rows, :-1])
        profile[rows] = values
    return (profile, where) if positions else profile


def sphere_lever_arms(arm) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`tdmp.SerialArm.lever_arms` of ``arm``, computed: (first, second), (S, n)."""
    lengths, travel, joint_steps, prismatic = [], [], [], []
    limit = 0
    for i, (_, translation, joint) in enumerate(arm.chain_steps):
        lengths.append(float(np.linalg.norm(translation)))
        moves = 0.0
        if joint is not None:
            joint_steps.append(i)
            prismatic.append(joint.kind == "prismatic")
            if joint.kind == "prismatic":
                moves = float(max(abs(arm.lower[limit]), abs(arm.upper[limit])))
            limit += 1
        travel.append(moves)
    first = np.zeros((arm.n_spheres, arm.n_joints))
    second = np.zeros_like(first)
    for s, frame in enumerate(arm.sphere_frames):
        reach = float(np.linalg.norm(arm.sphere_centers[s]))
        for j, step in enumerate(joint_steps):
            if frame < step + 1:
                continue
            distance = sum(lengths[step + 1:frame]) + sum(travel[step + 1:frame]) + reach
            first[s, j], second[s, j] = (1.0, 0.5) if prismatic[j] else (distance, distance)
    return first, second
