"""Inverse kinematics of a serial arm.

:func:`solve_inverse` is :meth:`tdmp.SerialArm.inverse`: Gauss-Newton on the tip's position
(or pose) error, each step projected into the joint limits, the redundancy resolved by a pull
towards the initial configuration in the Jacobian's null space, and every point of a batch
solved as it would be alone. :class:`tdmp.InverseKinematicsGoal` makes a DMP goal (a
configuration) of a task-space target with it.
"""

from __future__ import annotations

import numpy as np

from ..geometry.quaternion import (
    as_quaternions,
    from_rotation_matrix,
    raw_conjugate,
    raw_product,
    raw_rotation_vector,
)
from ..util.validation import TdmpError, as_float_array, check_positive, format_point

__all__ = ["NULL_SPACE_PULL", "solve_inverse"]

#: Fraction of the way back to the initial configuration per inverse-kinematics step, in
#: the null space of the tip's Jacobian (redundant arms only).
NULL_SPACE_PULL = 0.1


def solve_inverse(arm, points, *, orientations=None, initial=None, tolerance: float = 1e-9,
                  max_iterations: int = 200) -> np.ndarray:
    """:meth:`tdmp.SerialArm.inverse` of ``arm`` (its parameters and errors)."""
    points = as_float_array(points, "points")
    if points.ndim < 1 or points.shape[-1] != 3:
        raise TdmpError(f"points: expected shape (..., 3), got {points.shape}")
    if orientations is not None:
        orientations = as_quaternions(orientations, "orientations")
        if orientations.shape[:-1] != points.shape[:-1]:
            raise TdmpError(f"inverse: orientations of shape {orientations.shape} for "
                            f"points of shape {points.shape}; give one quaternion per "
                            f"point")
    tolerance = check_positive(tolerance, "inverse tolerance")
    max_iterations = check_positive(max_iterations, "inverse max_iterations", integer=True)
    initial = arm.home if initial is None else arm.joint_array(initial)
    try:
        q0 = np.broadcast_to(initial, points.shape[:-1] + (arm.n_joints,))
    except ValueError:
        raise TdmpError(f"inverse: initial of shape {initial.shape} does not match points "
                        f"of shape {points.shape}") from None
    # A start beyond the limits is moved into them first: the result must lie within.
    q0 = np.clip(q0, arm.lower, arm.upper)
    if points.size == 0:
        return q0.copy()
    if orientations is not None:
        return _inverse_pose(arm, points, orientations, q0, tolerance, max_iterations)
    q = q0.copy()
    flat_q = q.reshape(-1, arm.n_joints)
    tip_and_jacobian = arm.tip_and_jacobian_function().map(len(flat_q))
    for _ in range(max_iterations):
        tip, jac = tip_and_jacobian(flat_q.T)
        tip = np.asarray(tip).T.reshape(q.shape[:-1] + (3,))
        jac = np.asarray(jac).reshape(3, len(flat_q), arm.n_joints).transpose(1, 0, 2)
        jac = jac.reshape(q.shape[:-1] + (3, arm.n_joints))
        error = points - tip
        q, finished = _frozen_step(arm, q, q0, jac, error, tolerance)
        if finished:
            return q
        flat_q = q.reshape(-1, arm.n_joints)
    worst = np.unravel_index(int(np.argmax(np.abs(error).max(axis=-1))),
                             error.shape[:-1]) if error.ndim > 1 else ()
    raise TdmpError(f"inverse kinematics: the tip did not reach "
                    f"{format_point(points[worst])} within {tolerance:g} in "
                    f"{max_iterations} iterations (error {np.abs(error).max():.3g}); is it "
                    f"out of reach or beyond the joint limits?")


def _frozen_step(arm, q, q0, jac, error, tolerance: float):
    """(the next iterate, whether every point is within ``tolerance``): a point that is
    stays where it is, so that each point's solution is the one it gets alone, whatever
    else is solved in the same batch."""
    done = np.max(np.abs(error), axis=-1, initial=0.0) < tolerance
    if np.all(done):
        return q, True
    return np.where(done[..., None], q, _inverse_step(arm, q, q0, jac, error)), False


def _inverse_step(arm, q, q0, jac, error):
    """One step of inverse kinematics from ``q`` towards removing ``error`` (Jacobian
    ``jac``): Gauss-Newton through the pseudo-inverse (singular values below 1e-6 of the
    largest dropped), plus a pull towards ``q0`` in its exact null space, cut to 0.5 rad
    (far from the target the linearisation holds no further) and projected into the
    limits."""
    pinv = np.linalg.pinv(jac, rcond=1e-6)
    step = (pinv @ error[..., None])[..., 0]
    null = np.eye(arm.n_joints) - pinv @ jac
    step = step + NULL_SPACE_PULL * (null @ (q0 - q)[..., None])[..., 0]
    longest = np.max(np.abs(step), axis=-1, keepdims=True)
    step = step * np.minimum(1.0, 0.5 / np.maximum(longest, 1e-300))
    return np.clip(q + step, arm.lower, arm.upper)


def _inverse_pose(arm, points, orientations, q0, tolerance, max_iterations):
    """:func:`solve_inverse` for poses: Gauss-Newton on the 6-D error with the geometric
    Jacobian (the tip's position Jacobian over its angular one, omega_j =
    vee(dR/dq_j R^T)), the same projection into the limits, null-space pull and step cut
    as for positions."""
    q = q0.copy()
    lead, n = q.shape[:-1], arm.n_joints
    flat_q = q.reshape(-1, n)
    pose_and_jacobians = arm.pose_function().map(len(flat_q))
    for _ in range(max_iterations):
        tip, rotation, d_tip, d_rotation = (np.asarray(v) for v in
                                            pose_and_jacobians(flat_q.T))
        tip = tip.T.reshape(lead + (3,))
        rotation = rotation.T.reshape(lead + (3, 3))
        linear = d_tip.reshape(3, -1, n).transpose(1, 0, 2).reshape(lead + (3, n))
        d_rotation = d_rotation.reshape(3, 3, -1, n).transpose(2, 3, 0, 1)
        spin = d_rotation @ np.swapaxes(rotation.reshape(-1, 3, 3), -1, -2)[:, None]
        angular = np.stack([spin[..., 2, 1], spin[..., 0, 2], spin[..., 1, 0]], axis=-2)
        jac = np.concatenate([linear, angular.reshape(lead + (3, n))], axis=-2)
        current = from_rotation_matrix(rotation)
        turn = raw_rotation_vector(raw_product(orientations, raw_conjugate(current)))
        error = np.concatenate([points - tip, turn], axis=-1)
        q, finished = _frozen_step(arm, q, q0, jac, error, tolerance)
        if finished:
            return q
        flat_q = q.reshape(-1, n)
    worst = np.unravel_index(int(np.argmax(np.abs(error).max(axis=-1))),
                             error.shape[:-1]) if error.ndim > 1 else ()
    position, angle = (float(np.abs(error[worst][:3]).max()),
                       float(np.linalg.norm(error[worst][3:])))
    raise TdmpError(f"inverse kinematics: the tip did not reach the pose at "
                    f"{format_point(points[worst])} within {tolerance:g} in "
                    f"{max_iterations} iterations (position error {position:.3g} m, "
                    f"orientation error {angle:.3g} rad); is it out of reach, beyond the "
                    f"joint limits, or an orientation the arm cannot take there?")
