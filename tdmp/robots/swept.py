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

__all__ = ["MAX_HALVINGS", "TOLERANCE", "swept_clearance_profile"]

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
    pa, pb (C, P, dim) at distances da, db (C, P) (their radii taken off), and the largest
    curvature term of the points bounded by their chords (C,; 0 where none needed it).

    A point whose Lipschitz bound already clears ``threshold`` (C,) keeps it; only the others
    (the few near an obstacle) get the chord and curvature bound."""
    first, second = levers
    u = np.abs(qb - qa)                                                     # (C, n)
    lipschitz = 0.5 * (da + db - u @ first.T)                               # (C, P)
    bounds = lipschitz.copy()
    delta = np.zeros_like(lipschitz)
    rows, points = np.nonzero(lipschitz < threshold[:, None])
    if rows.size:
        chords = np.stack([pa[rows, points], pb[rows, points]], axis=1)      # (K, 2, dim)
        chord = np.full(len(rows), np.inf)
        for obstacle in obstacles:
            np.minimum(chord, segment_profile(obstacle, chords)[:, 0], out=chord)
        cumulative = np.cumsum(u, axis=1)
        curvature = 0.25 * np.einsum("kj,kj->k", second[points],
                                     (u * (2.0 * cumulative - u))[rows])
        bounds[rows, points] = np.maximum(lipschitz[rows, points],
                                          chord - radii[points] - curvature)
        delta[rows, points] = curvature
    return bounds.min(axis=1), delta.max(axis=1)


def _tight_bounds(arm, levers, radii, qa, qb, pa, pb, da, db, obstacles, threshold,
                  tolerance):
    """The chord-and-curvature bound of segments (C,), their parts halved while a part's
    bound stays below ``threshold`` (C,) with a curvature term above ``tolerance``: the
    smallest bound of the parts."""
    result = np.full(len(qa), np.inf)
    ids = np.arange(len(qa))
    for halvings in range(MAX_HALVINGS + 1):
        bound, delta = _chord_bounds(levers, radii, qa, qb, pa, pb, da, db, obstacles,
                                     threshold[ids])
        final = ((bound >= threshold[ids]) | (delta <= tolerance)
                 | (halvings == MAX_HALVINGS))
        np.minimum.at(result, ids[final], bound[final])
        again = ~final
        if not np.any(again):
            break
        ids, qa, qb, pa, pb, da, db = (x[again] for x in (ids, qa, qb, pa, pb, da, db))
        qm = 0.5 * (qa + qb)
        pm = arm.collision_points(qm)
        dm = _distances(pm, radii, obstacles)
        ids = np.concatenate([ids, ids])
        qa, qb = np.concatenate([qa, qm]), np.concatenate([qm, qb])
        pa, pb = np.concatenate([pa, pm]), np.concatenate([pm, pb])
        da, db = np.concatenate([da, dm]), np.concatenate([dm, db])
    return result


def swept_clearance_profile(arm, configurations, obstacle_lists, *, shared: bool = True,
                            care: float | None = None) -> np.ndarray:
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

    Returns
    -------
    ndarray, shape (B, T)
        Per sample k: a lower bound on the distance over the segment from sample k to
        sample k + 1, both ends included (the last sample: its own distance); +inf without
        obstacles.
    """
    configurations = np.asarray(configurations, dtype=float)
    n_batch, n_t, _ = configurations.shape
    radii = np.asarray(arm.collision_radii, dtype=float)
    lists = [list(obstacle_lists)] * n_batch if shared else [list(o) for o in obstacle_lists]
    profile = np.full((n_batch, n_t), np.inf)
    if not any(lists) or not radii.size:
        return profile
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
            floor = values.min(axis=1) if care is None else np.maximum(values.min(axis=1), care)
            threshold = np.broadcast_to(floor[:, None], segments.shape)
            r, k = np.nonzero(segments < threshold)
            if r.size:
                tight = _tight_bounds(arm, levers, radii, q[r, k], q[r, k + 1],
                                      points[r, k], points[r, k + 1], sample[r, k],
                                      sample[r, k + 1], obstacles, threshold[r, k], tolerance)
                segments[r, k] = np.maximum(segments[r, k], tight)
            values[:, :-1] = np.minimum(values[:, :-1], segments)
        profile[rows] = values
    return profile
