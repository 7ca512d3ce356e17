"""Cartesian pose DMPs: a position DMP and the quaternion DMP of Ude et al. (2014) on one
phase (:class:`CartesianDMP`); the quaternion DMP itself is :mod:`tdmp.pose.quaternion_dmp`.
"""

from __future__ import annotations

import numpy as np

from ..geometry.quaternion import (
    check_last_axis,
    check_nonzero,
)
from ..util.params import Parameterised
from ..util.validation import TdmpError, as_float_array
from .quaternion_dmp import QuaternionDMP, pose_dmp_settings

__all__ = ["CartesianDMP"]


class CartesianDMP(Parameterised):
    """A pose DMP: position by :class:`tdmp.DMP` (3 dimensions), orientation by
    :class:`QuaternionDMP`, on one phase and basis.

    Poses are (x, y, z, w, qx, qy, qz): position first, then the unit quaternion (w, x, y, z)
    scalar first. Weights are (..., 6, n_basis): three position rows (x, y, z), then three
    orientation rows (rotation axes x, y, z of the fixed frame). The settings are those of
    :class:`QuaternionDMP`, used by both parts (``path_iterations`` by the orientation only:
    the position's imitation is exact least squares on its path already).

    Parameters
    ----------
    n_basis, stiffness, damping, alpha, tau, goal_scaling, substeps, regularisation,
    path_iterations
        As in :class:`QuaternionDMP` and :class:`tdmp.DMP`.

    Examples
    --------
    >>> import numpy as np
    >>> from tdmp.pose import CartesianDMP, from_rotation_vector
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> s = 10 * t**3 - 15 * t**4 + 6 * t**5
    >>> poses = np.concatenate([np.outer(s, [0.3, 0.0, 0.2]),
    ...                         from_rotation_vector(np.outer(s, [0.0, 1.0, 0.0]))], axis=1)
    >>> dmp = CartesianDMP(n_basis=20)
    >>> w = dmp.imitate(t, poses)                                   # (6, 20)
    >>> y = dmp.rollout(w, poses[0], poses[-1], t)                  # (101, 7)
    """

    #: Old (US) spelling still accepted, with a FutureWarning.
    renamed = {"regularization": "regularisation"}

    def __init__(self, n_basis: int = 25, *, stiffness: float = 100.0,
                 damping: float | None = None, alpha: float = 4.0, tau: float | None = None,
                 goal_scaling: bool = False, substeps: int = 1,
                 regularisation: float = 1e-9, path_iterations: int = 1):
        settings = pose_dmp_settings("CartesianDMP", n_basis, stiffness, damping, alpha, tau,
                             goal_scaling, substeps, regularisation, path_iterations)
        self.__dict__.update(settings)
        #: The orientation part.
        self.orientation = QuaternionDMP(**settings)
        #: The position part (the orientation's basis DMP: one phase, one basis).
        self.position = self.orientation.basis_dmp

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"CartesianDMP({args})"

    @staticmethod
    def _poses(value, name: str, ndim=None) -> np.ndarray:
        """Validated (..., 7) poses with the quaternion part normalised."""
        poses = check_last_axis(as_float_array(value, name, ndim=ndim), name, 7,
                                 "poses (x, y, z, w, qx, qy, qz)")
        out = poses.copy()
        out[..., 3:] /= check_nonzero(poses[..., 3:], f"{name} (quaternion part, entries "
                                                       f"3-6)")[..., None]
        return out

    def _weights(self, weights) -> np.ndarray:
        weights = as_float_array(weights, "weights")
        if weights.ndim < 2 or weights.shape[-2:] != (6, self.n_basis):
            raise TdmpError(f"weights: expected shape (..., 6, {self.n_basis}) (3 position "
                            f"rows, then 3 orientation rows), got {weights.shape}")
        return weights

    def imitate(self, times, poses) -> np.ndarray:
        """Weights that reproduce pose demonstrations.

        Parameters
        ----------
        times : array_like, shape (T,)
        poses : array_like, shape (T, 7) or (M, T, 7)
            Position (x, y, z), then quaternion (w, x, y, z), per sample.

        Returns
        -------
        ndarray, shape (6, n_basis) or (M, 6, n_basis)
            Position rows, then orientation rows.
        """
        demos = self._poses(poses, "poses", ndim=(2, 3))
        position = self.position.imitate(times, demos[..., :3])
        orientation = self.orientation.imitate(times, demos[..., 3:])
        return np.concatenate([position, orientation], axis=-2)

    def rollout(self, weights, start, goal, times, *, derivatives: bool = False):
        """Roll out pose movements, batched over the leading axes.

        Parameters
        ----------
        weights : array_like, shape (..., 6, n_basis)
        start, goal : array_like, shape (..., 7)
            Poses (x, y, z, w, qx, qy, qz); leading axes broadcast against the weights'.
        times : array_like, shape (T,)
        derivatives : bool
            Also return velocities and accelerations: (..., T, 6), linear then angular.

        Returns
        -------
        poses : ndarray, shape (..., T, 7)
        velocities, accelerations : ndarray, shape (..., T, 6)
            Only when ``derivatives`` is true.
        """
        weights = self._weights(weights)
        start, goal = self._poses(start, "start"), self._poses(goal, "goal")
        position = self.position.rollout(weights[..., :3, :], start[..., :3], goal[..., :3],
                                         times, derivatives=derivatives)
        orientation = self.orientation.rollout(weights[..., 3:, :], start[..., 3:],
                                               goal[..., 3:], times, derivatives=derivatives)
        # both parts have the leading shape of weights, start and goal broadcast
        if not derivatives:
            return np.concatenate([position, orientation], axis=-1)
        return tuple(np.concatenate(pair, axis=-1) for pair in zip(position, orientation))

    def arrive(self, weights, start, goal, times) -> np.ndarray:
        """Weights whose pose ends exactly at the goal and at rest: :meth:`tdmp.DMP.arrive`
        on the position rows, :meth:`QuaternionDMP.arrive` on the orientation rows.

        Returns
        -------
        ndarray, shape (broadcast leading shape, 6, n_basis)
        """
        weights = self._weights(weights)
        start, goal = self._poses(start, "start"), self._poses(goal, "goal")
        position = self.position.arrive(weights[..., :3, :], start[..., :3], goal[..., :3],
                                        times)
        orientation = self.orientation.arrive(weights[..., 3:, :], start[..., 3:],
                                              goal[..., 3:], times)
        return np.concatenate([position, orientation], axis=-2)
