"""The EM loop of model switching (Algorithm 1, step 2), independent of any regression.

The loop keeps a label per training sample (its model, or -1 for "not in any model") and
alternates

* **M-step** and **E-step**, delegated to a callback ``e_step(labels)`` that fits one model
  per label group (eq. 26) and returns, for every sample j and group m, the posterior score
  p(m | q_j, w_j) of eqs. 21-24 (see :func:`likelihood` and :func:`local_support_prior`);
* **assignment** (eq. 27): each sample goes to its most probable model if that probability
  is at least ``p_min``, otherwise to the unsorted set D;
* **creation**: if |D| >= ``num_min`` the samples of D become a new model, otherwise they count
  as outliers; models left without samples are removed.

It stops when the labels no longer change, or after ``max_rounds`` rounds. The paper warns that
a model can be created from D and removed again forever (when D holds outliers that no model
explains); the guard here remembers every sample set a model was created from, and when D
repeats one of them it drops the sample of D with the lowest probability as an outlier
instead of creating the model again (the paper's second remedy), until D is smaller than
``num_min``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .validation import TdmpError, check_fraction, check_positive

__all__ = ["EMResult", "likelihood", "local_support_prior", "run_em"]


def local_support_prior(queries: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Eq. 24: model m may answer q unless some j has <q - c_j, c_m - c_j> < 0.

    Parameters
    ----------
    queries : ndarray, shape (n, k)
    centers : ndarray, shape (K, k)
        The centers c_m of the models' training queries (in the same, normalised, units).

    Returns
    -------
    ndarray of bool, shape (n, K)
        ``allowed[i, m]``; p(m | q_i) is uniform over the allowed models.
    """
    queries = np.atleast_2d(queries)
    centers = np.atleast_2d(centers)
    # offsets[i, j] = q_i - c_j; towards[m, j] = c_m - c_j
    offsets = queries[:, None, :] - centers[None, :, :]
    towards = centers[:, None, :] - centers[None, :, :]
    products = np.einsum("ijk,mjk->imj", offsets, towards)     # <q_i - c_j, c_m - c_j>
    return ~np.any(products < 0, axis=2)


def likelihood(costs: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 22 divided by its peak: exp(-c^2 / (2 sigma^2)), in (0, 1].

    Dividing by the Gaussian's peak 1 / (sqrt(2 pi) sigma) makes ``p_min`` a threshold on this
    number (a sample whose model reproduces it exactly scores 1).
    """
    return np.exp(-np.square(costs) / (2.0 * sigma**2))


@dataclass
class EMResult:
    """What the EM loop ended with.

    Attributes
    ----------
    labels : ndarray of int, shape (M,)
        Model of each sample, 0..K-1, or -1 for outliers.
    probabilities : ndarray, shape (M, K)
        The last E-step's scores for the final models.
    rounds : list of dict
        Per round: models, samples in D, created/removed models, outliers.
    stop_reason : str
    """

    labels: np.ndarray
    probabilities: np.ndarray
    rounds: list = field(default_factory=list)
    stop_reason: str = ""

    @property
    def n_models(self) -> int:
        return int(self.labels.max()) + 1 if np.any(self.labels >= 0) else 0

    @property
    def outliers(self) -> np.ndarray:
        return np.flatnonzero(self.labels < 0)


def _compact(labels: np.ndarray) -> np.ndarray:
    """Relabel groups 0..K-1 in order of their smallest sample index; keep -1."""
    out = np.full_like(labels, -1)
    for new, old in enumerate(sorted(set(labels[labels >= 0].tolist()),
                                     key=lambda g: int(np.flatnonzero(labels == g)[0]))):
        out[labels == old] = new
    return out


def run_em(initial_labels, e_step: Callable[[np.ndarray], np.ndarray], *, p_min: float,
           num_min: int, max_rounds: int = 10) -> EMResult:
    """Algorithm 1's model-switching loop; see the module docstring.

    Parameters
    ----------
    initial_labels : array_like of int, shape (M,)
        Initial models (-1: in D from the start).
    e_step : callable
        ``e_step(labels)`` -> probabilities (M, K) for the K groups of ``labels`` (which are
        0..K-1); it fits the groups' models first (the M-step).
    p_min : float
        Minimum posterior for a sample to join a model.
    num_min : int
        Minimum size of a new model; smaller unsorted sets are outliers.
    max_rounds : int
    """
    p_min = check_fraction(p_min, "p_min")
    num_min = check_positive(num_min, "num_min", integer=True)
    max_rounds = check_positive(max_rounds, "max_rounds", integer=True)
    labels = _compact(np.asarray(initial_labels, dtype=int).copy())
    m = labels.size
    outlier = np.zeros(m, dtype=bool)     # dropped for good by the cycle guard
    created: list[frozenset] = []
    rounds, stop = [], f"max_rounds ({max_rounds}) reached"
    probabilities = np.zeros((m, 0))
    unsorted = labels < 0
    if unsorted.sum() >= num_min:         # an initial D large enough is a model of its own
        labels[unsorted] = labels.max() + 1
    for _ in range(max_rounds):
        if not np.any(labels >= 0):
            raise TdmpError("model switching: no model left (every sample is an outlier); "
                            "lower p_min or num_min")
        probabilities = np.asarray(e_step(labels), dtype=float)
        k = int(labels.max()) + 1
        if probabilities.shape != (m, k):
            raise TdmpError(f"model switching: E-step returned shape {probabilities.shape}, "
                            f"expected {(m, k)}")
        best = np.argmax(probabilities, axis=1)
        best_p = probabilities[np.arange(m), best]
        new = np.where(best_p >= p_min, best, -1)
        new[outlier] = -1
        unsorted = np.flatnonzero((new < 0) & ~outlier)
        info = {"models": k, "unsorted": unsorted.size, "created": 0, "removed": 0}
        while unsorted.size >= num_min and frozenset(unsorted.tolist()) in created:
            # The create/remove cycle: drop the least probable sample instead.
            worst = unsorted[np.argmin(best_p[unsorted])]
            outlier[worst] = True
            unsorted = unsorted[unsorted != worst]
            info["dropped"] = info.get("dropped", 0) + 1
        if unsorted.size >= num_min:
            created.append(frozenset(unsorted.tolist()))
            new[unsorted] = k
            info["created"] = 1
        kept = set(new[new >= 0].tolist())
        info["removed"] = sum(1 for g in range(k) if g not in kept)
        new = _compact(new)
        info["outliers"] = int(np.sum(new < 0))
        rounds.append(info)
        if np.array_equal(new, labels):
            stop = "converged (assignments unchanged)"
            break
        labels = new
    else:
        probabilities = np.asarray(e_step(labels), dtype=float)
    return EMResult(labels=labels, probabilities=probabilities, rounds=rounds,
                    stop_reason=stop)
