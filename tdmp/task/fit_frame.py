"""What every phase of one task-oriented fit shares, and the grid check's profile.

:class:`FitFrame` fixes a fit's coordinates (predictions are ``mean + coordinates @
basis.T`` over :func:`target_basis`, queries normalised over ``query_bounds``) and its
clearance bands, and builds its :class:`tdmp.task.constrained_query.ConstrainedQuery` rows.
:func:`verification_profile` is what the grid check verifies per sample, and
:func:`closest_approaches` the samples the NLP constrains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constrained_query import ConstrainedQuery
from .nlp_settings import NLPSettings

__all__ = ["BASIS_CUTOFF", "FitContext", "FitFrame", "between_samples", "closest_approaches",
           "smooth_directions", "target_basis", "verification_profile"]

#: Smallest singular value of the demonstrations' weights (relative to the largest) whose
#: direction joins the NLP's weight basis (:func:`target_basis`).
BASIS_CUTOFF = 1e-6


def closest_approaches(profile: np.ndarray, threshold: float, width: int = 2) -> np.ndarray:
    """Samples around each local minimum of a clearance profile that lies below ``threshold``.

    Constraining these few points (and ``width`` neighbours on either side) instead of every
    sample keeps the NLP small; the verification pass adds any point the optimiser then
    pushes below the clearance.
    """
    n = profile.size
    interior = np.ones(n, dtype=bool)
    interior[1:] &= profile[1:] <= profile[:-1]
    interior[:-1] &= profile[:-1] <= profile[1:]
    minima = np.flatnonzero(interior & (profile < threshold))
    if minima.size == 0:
        return minima
    around = (minima[:, None] + np.arange(-width, width + 1)[None, :]).ravel()
    return np.unique(np.clip(around, 0, n - 1))


@dataclass
class FitFrame:
    """One fit's fixed frame: predictions are ``mean + coordinates @ basis.T``, queries are
    normalised by ``offset`` and ``scale``, constraints hold ``clearance`` (the task's plus the
    safety margin) and closest approaches within ``near`` are constrained."""

    task: object
    offset: np.ndarray
    scale: np.ndarray
    mean: np.ndarray
    basis: np.ndarray
    length: float
    clearance: float
    band: float
    max_log_precision: float
    #: What the grid check requires (the task's clearance, or more: room for the certificate).
    grid_clearance: float = 0.0
    initial: tuple = ()
    imitation_scale: float = 1.0
    #: Whether a network was set and checked on the grid in this fit.
    checked: bool = False
    #: query -> the reference movement block (d, n_basis + 2) of relative effort, or None.
    reference: object = None
    #: query -> the reach's linearisation (:attr:`ConstrainedQuery.reach`), or None.
    reach: object = None

    @property
    def near(self) -> float:
        return self.clearance + self.band

    def normalise(self, q) -> np.ndarray:
        return (np.asarray(q) - self.offset) / self.scale

    def coordinates(self, values) -> np.ndarray:
        return np.linalg.lstsq(self.basis, (np.atleast_2d(values) - self.mean).T,
                               rcond=None)[0].T

    def constrained(self, query, target, indices, where=None) -> ConstrainedQuery:
        """A constrained query at samples ``indices``, and at the points between samples
        where the movement was least near them (``where``: the profile's positions, T)."""
        indices = np.asarray(indices, dtype=int)
        query = np.asarray(query, dtype=float)
        return ConstrainedQuery(query=query, z=self.normalise(query),
                                indices=indices, start=self.task.start_for(query),
                                goal=self.task.goal_for(query), target=target,
                                between=between_samples(indices, where),
                                reference=None if self.reference is None
                                else self.reference(query),
                                reach=None if self.reach is None else self.reach(query))


def between_samples(indices: np.ndarray, where) -> np.ndarray:
    """The positions ``where[indices]`` that lie between samples (a dip of the path)."""
    if where is None or not indices.size:
        return np.zeros(0)
    found = np.asarray(where)[indices]
    return np.unique(found[found != indices])


def verification_profile(task, queries, rollouts) -> tuple[np.ndarray, np.ndarray]:
    """What the task fit verifies per sample (n, T) of rollouts, and where each value is
    attained (fractional sample positions, :meth:`tdmp.Task.constraint_points`).

    The constraint profile (:meth:`tdmp.Task.constraint_profile`: the clearance between
    samples too, the joint limits), and with a ``TaskCost(task_goal_tolerance=tol)`` at the
    last sample also clearance + (tol^2 - e^2) / (2 tol), e the distance of the task-space
    end from ``task_goal(q)``: below the clearance exactly where the movement ends farther
    than the tolerance from its target (as a joint limit enters the profile), and about
    clearance + tol - e near the tolerance. The NLP's task-goal rows are the same value.
    """
    profile, where = task.constraint_points(queries, rollouts)
    tolerance = task.cost.task_goal_tolerance
    if tolerance is None:
        return profile, where
    slack = task.clearance + (tolerance**2 - task.task_goal_error(queries, rollouts)**2) / (
        2.0 * tolerance)
    profile, where = np.array(profile, dtype=float), np.array(where, dtype=float)
    last = slack < profile[:, -1]
    profile[last, -1] = slack[last]
    where[last, -1] = profile.shape[1] - 1
    return profile, where


def target_basis(targets: np.ndarray, mean: np.ndarray, weight_basis, smooth) -> np.ndarray:
    """Basis (p x r) of the space the NLP moves predictions in, scaled to order one.

    Parameters
    ----------
    targets : ndarray, shape (m, p)
        The demonstrations' regression targets; ``mean`` their mean (p,).
    weight_basis : {"demos+smooth", "demos", "full"} or int
        :class:`tdmp.TaskOrientedRegression`'s setting: the demonstrations' directions
        (at most that many with an int), with the smoothest ones (``smooth()``, rows of
        :func:`smooth_directions`) besides, or every coordinate.
    """
    m, p = targets.shape
    if weight_basis == "full":
        spread = targets.std(axis=0)
        return np.diag(np.where(spread > 1e-9 * max(1.0, np.abs(targets).max()), spread,
                                1.0))
    _, singular, directions = np.linalg.svd(targets - mean, full_matrices=False)
    # Directions in which the demonstrations vary by less than BASIS_CUTOFF of their main
    # spread are left out: a singular vector is only determined to (data change) / sigma,
    # so those would turn with rounding-level changes of the data (1e-12 turns a direction
    # of sigma = 1e-9 sigma_0 by 1e-3) and take the fitted model with them.
    rank = int(np.sum(singular > BASIS_CUTOFF * max(singular[0], 1e-300)))
    if isinstance(weight_basis, int):
        rank = min(rank, weight_basis)
    vectors = [directions[:rank]]
    if weight_basis == "demos+smooth":
        vectors.append(smooth())
    # Orthonormalise the union; one scale for every direction keeps coordinates order one,
    # the imitation term the Euclidean weight-space error of eq. 16, and no direction flat.
    stacked = np.vstack(vectors)
    if stacked.shape[0] == 0:
        stacked = np.eye(p)[:1]
    q, r = np.linalg.qr(stacked.T)
    q = q[:, np.abs(np.diag(r)) > 1e-9]
    scale = max(float(singular[0]) if singular.size else 1.0, 1e-12) / np.sqrt(m)
    return q * scale


def smooth_directions(problem, count: int, p: int) -> np.ndarray:
    """The weight directions whose rollouts bend least sharply, per DMP dimension.

    Smallest generalised eigenvectors of (acceleration map)^T (acceleration map) against
    (position map)^T (position map): perturbations that move the path the most for the
    least acceleration. Regressed goal coordinates are added as they are; ``count``
    directions per DMP dimension of ``problem``, as rows of length ``p``.
    """
    from scipy.linalg import eigh

    rollout_map = problem.dmp.rollout_map(problem.times)
    position, acceleration = rollout_map.basis[0], rollout_map.basis[2]
    n_basis, d = problem.dmp.n_basis, problem.demos.dim
    gram_p = position.T @ position
    gram_p += 1e-9 * np.trace(gram_p) / n_basis * np.eye(n_basis)
    _, vectors = eigh(acceleration.T @ acceleration, gram_p)
    smooth = vectors[:, :count]
    smooth = smooth / np.linalg.norm(smooth, axis=0)
    rows = []
    for j in range(d):
        for k in range(smooth.shape[1]):
            row = np.zeros(p)
            row[j * n_basis:(j + 1) * n_basis] = smooth[:, k]
            rows.append(row)
    for j in range(p - d * n_basis):
        row = np.zeros(p)
        row[d * n_basis + j] = 1.0
        rows.append(row)
    return np.array(rows).reshape(-1, p)


@dataclass
class FitContext:
    """What every phase of one fit shares (built by :class:`tdmp.TaskOrientedRegression`).

    Attributes
    ----------
    problem : tdmp.Problem
    n_train : int
    n_kernels : int
    mean, basis : ndarray
        Predictions are ``mean + basis @ coordinates``.
    length : float
        Mean task-space path length of the demonstrations.
    settings : tdmp.task.nlp_settings.NLPSettings
        The NLP's objective weights, clearance (the task's plus the safety margin) and
        arrival term (here always a :class:`tdmp.problem.cost.Arrival`, possibly inactive),
        shared by the fixed-kernel SCP and IPOPT.
    initial : tuple
        LWR's (centers, log-precisions, coordinates), normalised.
    items : list of ConstrainedQuery
        Training queries first, then the collocation queries.
    grid : ndarray, shape (G, k)
        Verification queries.
    verify : callable
        ``verify(centers, log_precisions, coordinates)`` -> clearance profile of the grid
        (G, T) of that network (it also becomes the estimator's current network).
    add_violations : callable
        ``add_violations(items, grid_profile)`` -> items with new constraint points and
        queries.
    grid_clearance : float
        What every grid query must keep: the task's clearance, or more where the fit keeps
        room for the clearance certificate.
    """

    problem: object
    n_train: int
    n_kernels: int
    mean: np.ndarray
    basis: np.ndarray
    length: float
    settings: NLPSettings
    initial: tuple
    items: list
    grid: np.ndarray
    verify: object
    add_violations: object
    grid_clearance: float
