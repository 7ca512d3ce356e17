"""The whole arm's distance to obstacles: every collision sphere of a serial arm, at many
configurations, chunk by chunk."""

from __future__ import annotations

import numpy as np

from ..geometry.distances import check_obstacles
from ..geometry.shapes import NUMPY_OPS

__all__ = ["CHUNK", "DISTANCE_CHUNK", "arm_clearance"]

#: Configurations per chunk of the numpy kinematics, and per block of the distances.
CHUNK = 8192
DISTANCE_CHUNK = 1024


def arm_clearance(arm, q, obstacles) -> np.ndarray:
    """:meth:`tdmp.SerialArm.clearance` of ``arm``: the signed distance of every sphere to
    the nearest of ``obstacles``, per configuration of ``q`` (+inf without obstacles).

    The sphere centers are never stored for all configurations: chunk by chunk, they go
    straight into the obstacles' distance (:mod:`tdmp.geometry`). (Two threads over the
    chunks were slower: the operations are too short to hide the GIL.)"""
    q = arm.joint_array(q)
    obstacles = check_obstacles(obstacles, 3)
    flat = q.reshape(-1, arm.n_joints)
    out = np.full(len(flat), np.inf)
    if not len(obstacles) or not arm.n_spheres:
        return out.reshape(q.shape[:-1])
    # Spheres before the first movable joint (the base's) stand still: their distance
    # is one number, computed once.
    moves = arm.movable_before()[np.asarray(arm.sphere_frames, dtype=int)].any(axis=1)
    if not np.all(moves):
        still = arm.sphere_positions(arm.home)[~moves]
        out[:] = min(float(np.min(o.signed_distance(still) - arm.sphere_radii[~moves]))
                     for o in obstacles)
    moving = np.flatnonzero(moves)
    if not moving.size:
        return out.reshape(q.shape[:-1])
    radii = arm.sphere_radii[moving][:, None]

    def chunk(start: int) -> None:
        coords = arm.sphere_coordinates(flat[start:start + CHUNK], moving)  # 3 x (S', m)
        # The distances in smaller blocks than the kinematics: (S, m) arrays of the full
        # chunk fall out of the cache.
        for low in range(0, coords[0].shape[1], DISTANCE_CHUNK):
            block = [c[:, low:low + DISTANCE_CHUNK] for c in coords]
            best = out[start + low:start + low + DISTANCE_CHUNK]
            for obstacle in obstacles:
                distance = obstacle.distance_with(block, NUMPY_OPS)
                distance -= radii
                np.minimum(best, distance.min(axis=0), out=best)

    for start in range(0, len(flat), CHUNK):
        chunk(start)
    return out.reshape(q.shape[:-1])
