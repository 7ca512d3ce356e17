"""The rows every solver constrains: obstacle clearance of the whole task space, joint limits.

A task's constraints at a query come in *groups*, one value per group and rollout sample,
each required to be >= the clearance:

* one group per obstacle: the signed distance between the obstacle and the task space's
  collision geometry. Without an arm that is the movement itself, with a
  :class:`tdmp.PlanarArm` the end effector (a point), with a :class:`tdmp.SerialArm` its
  collision spheres. Over several spheres the group's value is the smooth minimum
  ``m - log(sum_s exp(-k (d_s - m))) / k`` (``m = min_s d_s``, ``d_s`` the distance of sphere
  s minus its radius, ``k`` the arm's ``softmin_sharpness``). It is a **lower bound** on the
  spheres' smallest distance, below it by at most ``log(S) / k`` (all S spheres equally
  near) and by about ``log(2) / k`` when two are, so a row that meets the clearance keeps
  every sphere clear, and it is differentiable where the plain minimum is not. With one
  point it is that point's distance, exactly.
* with joint limits (a :class:`tdmp.SerialArm`), one group ``clearance + softmin_j(q_j -
  lower_j, upper_j - q_j)`` in radians with sharpness :data:`LIMIT_SHARPNESS`: at or above
  the clearance exactly when every joint is within its limits (with a margin of at most
  ``log(2 n) / LIMIT_SHARPNESS``, 0.03 rad for 7 joints).

:class:`ConstraintRows` writes the values once and evaluates them in numpy (values and
gradients in DMP space, for the QPs and PI2) and in CasADi (for IPOPT); a test pins the two.
Reports (:meth:`tdmp.Task.clearance_profile`) use the plain minimum over spheres instead: the
sphere model's own distance.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..geometry.shapes import Obstacle

__all__ = ["LIMIT_SHARPNESS", "ConstraintRows", "PointSpace", "has_joint_limits"]

#: Sharpness (1/rad) of the joint-limit row's smooth minimum.
LIMIT_SHARPNESS = 100.0


@dataclass(frozen=True)
class PointSpace:
    """The task space of a task without an arm: the movement's own positions, in the plane
    (``workspace_dim = 2``) or in 3-D (``workspace_dim = 3``)."""

    workspace_dim: int = 2
    lower: ClassVar[None] = None
    upper: ClassVar[None] = None
    collision_radii: ClassVar[np.ndarray] = np.zeros(1)
    softmin_sharpness: ClassVar[float] = np.inf

    @staticmethod
    def forward(q) -> np.ndarray:
        return np.asarray(q, dtype=float)

    @staticmethod
    def collision_points(q) -> np.ndarray:
        return np.asarray(q, dtype=float)[..., None, :]

    @staticmethod
    def collision_jacobian(q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        return np.broadcast_to(np.eye(q.shape[-1]), q.shape[:-1] + (1, q.shape[-1],
                                                                    q.shape[-1]))

    @staticmethod
    def forward_casadi(q):
        return tuple(q[:, i] for i in range(q.shape[1]))

    @staticmethod
    def collision_points_casadi(q) -> list[tuple]:
        return [tuple(q[:, i] for i in range(q.shape[1]))]


def has_joint_limits(space) -> bool:
    """Whether a task space has a finite joint limit (a serial arm's, from its URDF)."""
    return space.lower is not None and bool(np.any(np.isfinite(space.lower))
                                            or np.any(np.isfinite(space.upper)))


def _softmin(values: np.ndarray, sharpness: float, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth minimum along ``axis`` and its weights (the gradient w.r.t. each value)."""
    low = values.min(axis=axis, keepdims=True)
    finite = np.isfinite(low)
    shifted = np.exp(-sharpness * np.where(finite, values - low, 0.0))
    total = shifted.sum(axis=axis, keepdims=True)
    value = np.where(finite, low - np.log(total) / sharpness, low)
    return np.squeeze(value, axis=axis), shifted / total


def _softmin_casadi(values: list, sharpness: float):
    import casadi as ca

    low = values[0]
    for v in values[1:]:
        low = ca.fmin(low, v)
    total = 0
    for v in values:
        total = total + ca.exp(-sharpness * (v - low))
    return low - ca.log(total) / sharpness


class ConstraintRows:
    """The constraint groups of one query (module docstring): obstacles, then limits.

    Parameters
    ----------
    space : PointSpace, PlanarArm or SerialArm
        The task space (``task.space``).
    obstacles : list of Obstacle
        The query's obstacles.
    clearance : float
        The task's clearance: the limit row's offset.
    """

    def __init__(self, space, obstacles, clearance: float):
        self.space = space
        self.obstacles = list(obstacles)
        self.clearance = float(clearance)
        self.radii = np.asarray(space.collision_radii, dtype=float)
        self.sharpness = float(space.softmin_sharpness)
        self.has_limits = has_joint_limits(space)
        if self.has_limits:
            self.lower = np.asarray(space.lower, float)
            self.upper = np.asarray(space.upper, float)
            self.limit_joints = [(j, +1.0, self.lower[j]) for j in range(len(self.lower))
                                 if np.isfinite(self.lower[j])]
            self.limit_joints += [(j, -1.0, self.upper[j]) for j in range(len(self.upper))
                                  if np.isfinite(self.upper[j])]
        self.n_obstacles = len(self.obstacles)
        self.n_groups = self.n_obstacles + int(self.has_limits)

    def __len__(self) -> int:
        return self.n_groups

    def planar_obstacle(self, group: int) -> Obstacle | None:
        """The obstacle of a group whose task-space geometry is one planar point (the rows
        :func:`tdmp.refine.demo_cost.penetration_rows` may push), else None."""
        if group < self.n_obstacles and self.radii.size == 1 and self.obstacles[group].dim == 2:
            return self.obstacles[group]
        return None

    def describe(self, group: int) -> str:
        return f"obstacle {group}" if group < self.n_obstacles else "the joint limits"

    # ------------------------------------------------------------------ numpy
    def _limit_margins(self, positions: np.ndarray) -> np.ndarray:
        return np.stack([sign * (positions[..., j] - bound)
                         for j, sign, bound in self.limit_joints], axis=-1)

    def values(self, positions) -> np.ndarray:
        """Group values for DMP-space positions (..., T, d): shape (..., G, T)."""
        return self.values_and_gradients(positions, gradients=False)[0]

    def values_and_gradients(self, positions, gradients: bool = True):
        """Values (..., G, T) and, if asked, their gradients w.r.t. the positions
        (..., G, T, d)."""
        positions = np.asarray(positions, dtype=float)
        lead, d = positions.shape[:-1], positions.shape[-1]
        if self.radii.size > 1 and self.n_groups:
            return self._compiled(positions, gradients)
        values, grads = [], []
        if self.obstacles:
            points = self.space.collision_points(positions)               # (..., T, P, D)
            # Without an arm the collision point is the position itself: its Jacobian is
            # the identity, and the product with it (an einsum per obstacle) is skipped.
            point_space = isinstance(self.space, PointSpace)
            jacobian = (self.space.collision_jacobian(positions)
                        if gradients and not point_space else None)
            for obstacle in self.obstacles:
                if gradients:
                    distance, normal = obstacle.distance_and_gradient(points)
                else:
                    distance = obstacle.signed_distance(points)
                distance = distance - self.radii                              # (..., T, P)
                if self.radii.size == 1:
                    value, weights = distance[..., 0], np.ones_like(distance)
                else:
                    value, weights = _softmin(distance, self.sharpness, axis=-1)
                values.append(value)
                if gradients and point_space:
                    grads.append(normal[..., 0, :])
                elif gradients:
                    normal = normal * weights[..., None]                      # (..., T, P, D)
                    grads.append(np.einsum("...pc,...pcj->...j", normal, jacobian))
        if self.has_limits:
            margins = self._limit_margins(positions)                       # (..., T, L)
            value, weights = _softmin(margins, LIMIT_SHARPNESS, axis=-1)
            values.append(self.clearance + value)
            if gradients:
                grad = np.zeros(lead + (d,))
                for k, (j, sign, _) in enumerate(self.limit_joints):
                    grad[..., j] += sign * weights[..., k]
                grads.append(grad)
        if not values:
            empty = np.zeros(lead[:-1] + (0, lead[-1]))
            return empty, (np.zeros(empty.shape + (d,)) if gradients else None)
        stacked = np.stack(values, axis=-2)
        return stacked, (np.stack(grads, axis=-3) if gradients else None)

    def along(self, positions, gradients: bool = True, floor: float | None = None):
        """The group values between samples too, for movements (..., T, d): values
        (..., G, T), their gradients w.r.t. the positions where each is attained (..., G, T,
        d) or None, and where, as fractional sample positions (..., G, T). With ``floor``,
        obstacle values at or above it may be lower bounds of the segments' minima
        (:func:`tdmp.geometry.polyline.polyline_profile`); below it they are exact.

        Without an arm an obstacle's value at sample k is the least distance of the path's
        segments near it (:func:`tdmp.geometry.polyline.polyline_profile`), attained at
        ``(1 - f) y_j + f y_{j+1}`` with ``j + f`` the position given: its gradient w.r.t.
        the positions is the distance's gradient there times ``1 - f`` (sample j) and ``f``
        (sample j + 1). With an arm the values are the samples' (the solvers' rows; the
        swept motion between samples is checked by :meth:`tdmp.Task.constraint_profile`,
        and where it dips the solvers constrain that configuration too,
        :meth:`tdmp.Task.constraint_points`).
        """
        positions = np.asarray(positions, dtype=float)
        samples = np.broadcast_to(np.arange(positions.shape[-2], dtype=float),
                                  positions.shape[:-2] + (self.n_groups, positions.shape[-2]))
        if not isinstance(self.space, PointSpace) or not self.obstacles:
            values, grads = self.values_and_gradients(positions, gradients)
            return values, grads, samples.copy()
        from ..geometry.polyline import polyline_profile

        values, grads, where = [], [], []
        for obstacle in self.obstacles:
            found = polyline_profile(obstacle, positions, gradients, floor)
            values.append(found.values)
            grads.append(found.gradients)
            where.append(found.positions)
        return (np.stack(values, axis=-2), np.stack(grads, axis=-3) if gradients else None,
                np.stack(where, axis=-2))

    def _compiled(self, positions: np.ndarray, gradients: bool):
        """A serial arm's rows by the SX function of :meth:`casadi`, mapped over the
        configurations: the numpy kinematics of the arm's spheres spent milliseconds per
        call in Python on the few hundred configurations the solvers ask for at a time.
        Tests pin these values to the numpy sphere model and to finite differences."""
        import casadi as ca

        lead, d = positions.shape[:-1], positions.shape[-1]
        flat = positions.reshape(-1, d)
        function = _configuration_rows_jacobian(self.space, tuple(self.obstacles),
                                                self.clearance, d, gradients)
        outputs = function.map(max(len(flat), 1))(ca.DM(flat.T) if len(flat)
                                                   else ca.DM.zeros(d, 1))
        values = np.asarray(outputs[0] if gradients else outputs).reshape(self.n_groups, -1)
        values = values[:, :len(flat)]
        shaped = np.moveaxis(values.reshape((self.n_groups,) + lead), 0, -2)
        if not gradients:
            return shaped, None
        jacobian = np.asarray(outputs[1]).reshape(self.n_groups, -1, d)[:, :len(flat)]
        return shaped, np.moveaxis(jacobian.reshape((self.n_groups,) + lead + (d,)), 0, -3)

    # ------------------------------------------------------------------ CasADi
    def casadi(self, positions) -> list:
        """The group values as CasADi columns, for positions ``positions`` (MX, rows =
        samples, columns = DMP dimensions).

        With several collision points (a serial arm) the rows of one configuration are an
        SX function built once (:func:`_configuration_rows`) and mapped over the samples: the
        same expressions written on MX columns made IPOPT's exact Hessian of a Panda task
        take gigabytes."""
        import casadi as ca

        if self.radii.size > 1 and isinstance(positions, ca.MX):
            function = _configuration_rows(self.space, tuple(self.obstacles), self.clearance,
                                           positions.shape[1])
            values = function.map(positions.shape[0])(positions.T)      # (G, samples)
            return [values[g, :].T for g in range(self.n_groups)]
        return self._casadi_rows(positions)

    def _casadi_rows(self, positions) -> list:
        rows = []
        if self.obstacles:
            points = self.space.collision_points_casadi(positions)
            for obstacle in self.obstacles:
                distances = [obstacle.signed_distance_casadi(*point) - float(radius)
                             for point, radius in zip(points, self.radii)]
                rows.append(distances[0] if len(distances) == 1
                            else _softmin_casadi(distances, self.sharpness))
        if self.has_limits:
            margins = [sign * (positions[:, j] - float(bound))
                       for j, sign, bound in self.limit_joints]
            rows.append(self.clearance + _softmin_casadi(margins, LIMIT_SHARPNESS))
        return rows


@functools.lru_cache(maxsize=64)
def _configuration_rows(space, obstacles: tuple, clearance: float, d: int):
    """SX function q (1 x d) -> the group values (G x 1) of one configuration."""
    import casadi as ca

    q = ca.SX.sym("q", 1, d)
    rows = ConstraintRows(space, obstacles, clearance)._casadi_rows(q)
    return ca.Function("constraint_rows", [q.T], [ca.vertcat(*rows)])


@functools.lru_cache(maxsize=64)
def _configuration_rows_jacobian(space, obstacles: tuple, clearance: float, d: int,
                                 gradients: bool):
    """SX function q (d,) -> group values (G,) [and their Jacobian (G, d)]."""
    import casadi as ca

    rows = _configuration_rows(space, obstacles, clearance, d)
    q = ca.SX.sym("q", d)
    values = rows(q)
    outputs = [values, ca.jacobian(values, q)] if gradients else [values]
    return ca.Function("constraint_rows_jacobian", [q], outputs)
