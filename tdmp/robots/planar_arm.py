"""Planar serial arm: forward kinematics, Jacobian and inverse kinematics.

Forward kinematics is written once (:meth:`PlanarArm._forward`, elementwise with ``cos``/``sin``
passed in) and serves numpy and CasADi alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..util.validation import TdmpError, as_float_array, check_choice, format_point
from .joints import joint_angles

__all__ = ["PlanarArm"]


@dataclass(frozen=True)
class PlanarArm:
    """A planar arm of revolute joints, base at the origin, joint angles relative.

    Joint ``k``'s absolute angle is ``q_0 + ... + q_k``; the end effector is
    ``sum_k l_k (cos, sin)(q_0 + ... + q_k)``.

    Parameters
    ----------
    link_lengths : sequence of float
        One positive length per link (= per joint).
    """

    link_lengths: Sequence[float]

    def __post_init__(self):
        lengths = as_float_array(self.link_lengths, "PlanarArm link_lengths", ndim=1)
        if lengths.size == 0 or np.any(lengths <= 0):
            raise TdmpError(f"PlanarArm link_lengths: need one or more lengths > 0, "
                            f"got {tuple(lengths)}")
        object.__setattr__(self, "link_lengths", tuple(float(v) for v in lengths))

    @property
    def n_joints(self) -> int:
        return len(self.link_lengths)

    @property
    def reach(self) -> float:
        return float(sum(self.link_lengths))

    def lever_arms(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the end effector's motion per joint (:mod:`tdmp.robots.swept`): the
        speed ``|d tip / d q_j| <= first[0, j]`` and the curvature lever ``second[0, j]``
        (here both the reach from joint j outwards: the links from j on)."""
        outwards = np.cumsum(np.asarray(self.link_lengths)[::-1])[::-1]
        return outwards[None, :].copy(), outwards[None, :].copy()

    def _forward(self, joints, cos, sin):
        """End effector (x, y) from a sequence of per-joint angles (arrays or expressions)."""
        x = y = 0.0
        angle = 0.0
        for length, q in zip(self.link_lengths, joints):
            angle = angle + q
            x = x + length * cos(angle)
            y = y + length * sin(angle)
        return x, y

    def joint_array(self, q) -> np.ndarray:
        """Joint angles ``q`` as a float array (..., n_joints), checked: one line naming the
        shape otherwise."""
        return joint_angles(q, self.n_joints)

    def forward(self, q) -> np.ndarray:
        """End-effector positions for joint angles ``q`` of shape (..., n_joints): (..., 2)."""
        q = self.joint_array(q)
        x, y = self._forward(np.moveaxis(q, -1, 0), np.cos, np.sin)
        return np.stack([x, y], axis=-1)

    def joint_positions(self, q) -> np.ndarray:
        """The base, every joint and the end effector for joint angles ``q`` of shape
        (..., n_joints): (..., n_joints + 1, 2), the links' ends in order (for drawing)."""
        q = self.joint_array(q)
        absolute = np.cumsum(q, axis=-1)
        lengths = np.asarray(self.link_lengths)
        links = np.stack([lengths * np.cos(absolute), lengths * np.sin(absolute)], axis=-1)
        base = np.zeros(q.shape[:-1] + (1, 2))
        return np.concatenate([base, np.cumsum(links, axis=-2)], axis=-2)

    def forward_casadi(self, q):
        """Forward kinematics of a CasADi matrix ``q`` of shape (T, n_joints): (x, y) columns."""
        import casadi as ca

        if q.shape[1] != self.n_joints:
            raise TdmpError(f"joint angles: expected {self.n_joints} columns, got {q.shape}")
        return self._forward([q[:, k] for k in range(self.n_joints)], ca.cos, ca.sin)

    def jacobian(self, q) -> np.ndarray:
        """d(end effector)/d(q): shape (..., 2, n_joints)."""
        q = self.joint_array(q)
        absolute = np.cumsum(q, axis=-1)
        # Column k collects the links from k outwards.
        dx = -np.asarray(self.link_lengths) * np.sin(absolute)
        dy = np.asarray(self.link_lengths) * np.cos(absolute)
        dx = np.flip(np.cumsum(np.flip(dx, -1), -1), -1)
        dy = np.flip(np.cumsum(np.flip(dy, -1), -1), -1)
        return np.stack([dx, dy], axis=-2)

    def inverse(self, points, *, elbow: str = "up", initial=None,
                tolerance: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
        """Joint angles that put the end effector at ``points`` (shape (..., 2)).

        Two links: closed form. ``elbow="up"`` takes the solution with ``q_1 <= 0`` (the elbow on
        the counter-clockwise side of the base-to-target line, above it for a target in front),
        ``"down"`` the one with ``q_1 >= 0``. Other numbers of links: damped least squares from
        ``initial`` (required), and ``elbow`` is ignored.

        Raises
        ------
        TdmpError
            If a point is out of reach (two links) or the iteration does not converge.
        """
        points = as_float_array(points, "points")
        if points.ndim < 1 or points.shape[-1] != 2:
            raise TdmpError(f"points: expected shape (..., 2), got {points.shape}")
        check_choice(elbow, ("up", "down"), "elbow")
        if self.n_joints == 2:
            return self._inverse_two_link(points, elbow)
        if initial is None:
            raise TdmpError(f"inverse kinematics of a {self.n_joints}-link arm needs `initial` "
                            f"joint angles (closed form only for 2 links)")
        return self._inverse_numeric(points, self.joint_array(initial), tolerance, max_iterations)

    def _inverse_two_link(self, points: np.ndarray, elbow: str) -> np.ndarray:
        l1, l2 = self.link_lengths
        x, y = points[..., 0], points[..., 1]
        cos_q2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        bad = np.abs(cos_q2) > 1.0 + 1e-12
        if np.any(bad):
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            p = points[index] if index else points
            raise TdmpError(f"inverse kinematics: point {format_point(p)} at index "
                            f"{index} is out of reach (radius {abs(l1 - l2):g} to {l1 + l2:g})")
        q2 = np.arccos(np.clip(cos_q2, -1.0, 1.0))
        if elbow == "up":
            q2 = -q2
        q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
        return np.stack([q1, q2], axis=-1)

    def _inverse_numeric(self, points, initial, tolerance, max_iterations):
        q = np.broadcast_to(initial, points.shape[:-1] + (self.n_joints,)).copy()
        damping = 1e-6
        for _ in range(max_iterations):
            error = points - self.forward(q)
            if np.max(np.abs(error), initial=0.0) < tolerance:
                return q
            jac = self.jacobian(q)
            jjt = jac @ np.swapaxes(jac, -1, -2) + damping * np.eye(2)
            q = q + (np.swapaxes(jac, -1, -2) @ np.linalg.solve(jjt, error[..., None]))[..., 0]
        raise TdmpError(f"inverse kinematics did not converge in {max_iterations} iterations "
                        f"(largest error {np.max(np.abs(error)):.3g}); is a point out of reach?")

    # ----------------------------------- the task-space interface (tdmp.problem.constraints)
    workspace_dim = 2
    lower = upper = None
    softmin_sharpness = np.inf   # one collision point: no minimum to smooth

    @property
    def collision_radii(self) -> np.ndarray:
        """The end effector alone meets obstacles: one point, radius 0."""
        return np.zeros(1)

    def collision_points(self, q) -> np.ndarray:
        """(..., 1, 2): the end effector."""
        return self.forward(q)[..., None, :]

    def collision_jacobian(self, q) -> np.ndarray:
        """(..., 1, 2, n_joints)."""
        return self.jacobian(q)[..., None, :, :]

    def collision_points_casadi(self, q) -> list[tuple]:
        return [self.forward_casadi(q)]
