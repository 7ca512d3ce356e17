"""The EM loop of model switching (Algorithm 1, step 2), independent of any regression.

The loop keeps a label per training sample (its model, or -1 for "not in any model") and
alternates

* **M-step** and **E-step**, delegated to a callback ``e_step(labels)`` that fits one model
  per label group and returns, for every sample j and group m, the posterior score
  p(m | q_j, w_j) of eqs. 21-24 (see :func:`likelihood` and :func:`local_support_prior`);
* **assignment** (eq. 27): each sample goes to its most probable model if that probability
  is at least ``p_min``, otherwise to the unsorted set D;
* **removal and creation**: a model left with fewer than ``num_min`` samples is removed and
  its samples join D (a model is never smaller than a new one may be; a one-sample "model"
  regresses nothing); then the samples of D become new models: all of them (the paper), or,
  given an ``adjacency`` between samples, each connected group of D of at least ``num_min``
  samples (a local model is a neighbourhood of queries: two deviant samples far apart with
  good samples between them are two outliers, not a model). Given ``self_scores``, a group
  becomes a model only if the model fitted on it alone predicts each of its samples from
  the others (every leave-one-out score at least ``p_min``); otherwise its least probable
  sample under the current models is dropped as an outlier and the rest of the group is
  tried again.
  Without this test an outlier and its good neighbour, both badly explained while the
  outlier drags the model, became a model together, and eq. 24's prior then gave that model
  the neighbourhood. (The initial unsorted groups become models without the test: they are
  the caller's, unless ``unsorted_models=False``.) Given ``distances`` too, a connected
  group of D smaller than ``num_min`` first takes its nearest linked samples from the
  models until it has ``num_min`` (:func:`_grown`): from one model holding both sides of a
  singular point, the samples next to it leave one per side, and alone they would never be a
  model. Samples of D left over count as outliers;
* **merging** (given ``merge_scores``, not in the paper): linked models whose union scores
  every one of its samples at least ``p_min`` become one (:func:`_merge_models`), so that
  the pieces one side was peeled into join again.

It stops when the labels no longer change, or after ``max_rounds`` rounds. The paper warns that
a model can be created from D and removed again forever (when D holds outliers that no model
explains); the guard here remembers every sample set a model was created from, and when D
repeats one of them it drops the sample of D with the lowest probability as an outlier
instead of creating the model again (the paper's second remedy), until D is smaller than
``num_min`` (with ``adjacency``: per connected group of D).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..util.choices import rounded
from ..util.validation import TdmpError, check_choice, check_fraction, check_positive

__all__ = ["LIKELIHOODS", "EMResult", "likelihood", "local_support_prior", "run_em"]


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


#: The forms of eq. 22 (:func:`likelihood`): the paper's, and the Gaussian of the cost.
LIKELIHOODS = ("paper", "squared")


def likelihood(costs: np.ndarray, sigma: float, form: str = "paper") -> np.ndarray:
    """Eq. 22 divided by its peak, in (0, 1].

    ``form="paper"``: exp(-c / (2 sigma)), as the paper writes eq. 22 (the cost c of eq. 23
    is already a squared error). ``form="squared"``: exp(-c^2 / (2 sigma^2)), a Gaussian
    density of the cost itself (tdmp's form before; docs/equations.md compares the two).
    Dividing by the peak 1 / (sqrt(2 pi) sigma) makes ``p_min`` a threshold on this number
    (a sample whose model reproduces it exactly scores 1).
    """
    costs = np.asarray(costs, dtype=float)
    if form == "paper":
        return np.exp(-costs / (2.0 * sigma))
    if form == "squared":
        return np.exp(-np.square(costs) / (2.0 * sigma**2))
    check_choice(form, LIKELIHOODS, "likelihood form")
    # a name of LIKELIHOODS with no formula above: a programming error, not an input one
    raise AssertionError(f"likelihood form {form!r} has no formula")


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
        Per round: ``models`` scored, ``unsorted`` (samples in D), ``dissolved`` (models
        below ``num_min``), ``created``/``removed`` models, ``dropped`` (by the cycle
        guard), ``incoherent`` (candidate groups that did not predict their own samples),
        ``outliers`` and ``labels`` (the assignments the round ended with).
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


def _groups(members: np.ndarray, adjacency: np.ndarray | None) -> list[np.ndarray]:
    """``members`` as one group (no adjacency) or split into connected components."""
    if adjacency is None or members.size == 0:
        return [members] if members.size else []
    from scipy.sparse.csgraph import connected_components

    count, component = connected_components(adjacency[np.ix_(members, members)],
                                            directed=False)
    return [members[component == c] for c in range(count)]


def _assign(probabilities, outlier, p_min: float, num_min: int):
    """Each sample to its most probable model if that reaches ``p_min`` (eq. 27), models
    left with fewer than ``num_min`` samples dissolved: (labels, best probabilities, the
    round's record)."""
    m, k = probabilities.shape
    best = np.argmax(probabilities, axis=1)
    best_p = probabilities[np.arange(m), best]
    new = np.where(best_p >= p_min, best, -1)
    new[outlier] = -1
    sizes = np.bincount(new[new >= 0], minlength=k)
    shrunk = np.flatnonzero((sizes > 0) & (sizes < num_min))
    new[np.isin(new, shrunk)] = -1
    info = {"models": k, "unsorted": int(np.sum((new < 0) & ~outlier)), "created": 0,
            "removed": 0, "dissolved": int(shrunk.size)}
    return new, best_p, info


def _grown(group, new, adjacency, distances, num_min: int) -> np.ndarray:
    """``group`` with its nearest linked samples that are in a model, up to ``num_min``."""
    group = list(group.tolist())
    while len(group) < num_min:
        linked = np.flatnonzero(adjacency[group].any(axis=0) & (new >= 0))
        linked = np.setdiff1d(linked, group)
        if linked.size == 0:
            break
        nearest = linked[np.argmin(distances[np.ix_(group, linked)].min(axis=0))]
        group.append(int(nearest))
    return np.array(sorted(group), dtype=int)


def _create_models(new, unsorted, best_p, outlier, created: list, info: dict, *,
                   p_min: float, num_min: int, adjacency, self_scores,
                   distances=None) -> None:
    """New models (in place in ``new``) from the unsorted samples' connected groups of at
    least ``num_min`` that explain themselves; the create/remove cycle and incoherent groups
    lose their least probable sample to the outliers (in place in ``outlier``). Given
    ``distances``, a smaller group first takes its nearest linked samples from the models
    (:func:`_grown`)."""
    k = info["models"]
    pending = _groups(unsorted, adjacency)
    while pending:
        group = seed = pending.pop()
        if group.size < num_min and distances is not None and adjacency is not None:
            group = _grown(seed, new, adjacency, distances, num_min)
        if group.size < num_min:
            continue
        repeated = frozenset(group.tolist()) in created
        own = None if repeated or self_scores is None else np.asarray(self_scores(group))
        incoherent = own is not None and bool(np.any(own < p_min))
        if repeated or incoherent:
            # The create/remove cycle, or a group that does not explain itself: drop
            # its least probable sample under the models as they are. (Not the one with
            # the lowest self-score: of two samples that do not predict each other, each
            # scores about as badly as the other; the models tell which one is off.)
            # (Of a grown group, only its unsorted samples can be dropped.)
            worst = seed[np.argmin(best_p[seed])]
            outlier[worst] = True
            info["dropped"] = info.get("dropped", 0) + 1
            if incoherent:
                info["incoherent"] = info.get("incoherent", 0) + 1
            pending += _groups(seed[seed != worst], adjacency)
            continue
        if group.size > seed.size:
            info["grown"] = info.get("grown", 0) + 1
        created.append(frozenset(group.tolist()))
        new[group] = k + info["created"]
        info["created"] += 1


def _merge_models(new, adjacency, merge_scores, merged: set, info: dict, *,
                  p_min: float) -> None:
    """Merge (in place in ``new``) linked models whose union explains each of its samples
    (every ``merge_scores(union)`` at least ``p_min``), best union first, each model once a
    round; a union merged before is not merged again (EM split it since)."""
    k = int(new.max()) + 1 if np.any(new >= 0) else 0
    candidates = []
    for a in range(k):
        for b in range(a + 1, k):
            in_a, in_b = new == a, new == b
            if not (in_a.any() and in_b.any()) or not np.any(adjacency[np.ix_(in_a, in_b)]):
                continue
            union = np.flatnonzero(in_a | in_b)
            key = frozenset(union.tolist())
            if key in merged:
                continue
            worst = float(np.min(merge_scores(union)))
            if worst >= p_min:
                candidates.append((-worst, a, b, key))
    used = set()
    # best union first; ties by the models' order, on any CPU
    for _, a, b, key in sorted(candidates, key=lambda c: (rounded(c[0]), c[1], c[2])):
        if a in used or b in used:
            continue
        used |= {a, b}
        merged.add(key)
        new[new == b] = a
        info["merged"] = info.get("merged", 0) + 1


def _checked_graph(adjacency, distances, m: int):
    """``adjacency`` (bool) and ``distances`` (float) as arrays of shape (m, m), or None."""
    if adjacency is not None:
        adjacency = np.asarray(adjacency, dtype=bool)
        if adjacency.shape != (m, m):
            raise TdmpError(f"model switching: adjacency has shape {adjacency.shape}, "
                            f"expected {(m, m)}")
    if distances is not None:
        distances = np.asarray(distances, dtype=float)
        if adjacency is None or distances.shape != (m, m):
            raise TdmpError(f"model switching: distances need an adjacency and shape "
                            f"{(m, m)}, got {distances.shape}")
    return adjacency, distances


def _dissolve_shrunk(new, k: int, num_min: int, info: dict) -> None:
    """Grown models took samples from the others: one of the round's first ``k`` models left
    below ``num_min`` is dissolved (in place in ``new``)."""
    sizes = np.bincount(new[new >= 0], minlength=k)
    shrunk = np.flatnonzero((sizes[:k] > 0) & (sizes[:k] < num_min))
    if shrunk.size:
        new[np.isin(new, shrunk)] = -1
        info["dissolved"] += int(shrunk.size)


def run_em(initial_labels, e_step: Callable[[np.ndarray], np.ndarray], *, p_min: float,
           num_min: int, max_rounds: int = 10, adjacency=None,
           self_scores: Callable[[np.ndarray], np.ndarray] | None = None,
           distances=None,
           merge_scores: Callable[[np.ndarray], np.ndarray] | None = None,
           unsorted_models: bool = True) -> EMResult:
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
        Minimum size of a model: a model left with fewer samples is removed, and unsorted
        groups (per connected group with ``adjacency``) smaller than it are outliers.
    max_rounds : int
    adjacency : array_like of bool, shape (M, M), optional
        Which samples are neighbours; new models are made of connected samples only.
    self_scores : callable, optional
        ``self_scores(group)`` -> the leave-one-out scores (len(group),) of the samples of a
        candidate new model under a model fitted on that group alone.
    distances : array_like, shape (M, M), optional
        Distances between the samples (with ``adjacency``): an unsorted group smaller than
        ``num_min`` then takes its nearest linked samples from the models it borders until
        it has ``num_min``, and is a candidate model like the others.
    merge_scores : callable, optional
        ``merge_scores(union)`` -> the scores (len(union),) of the samples of two linked
        models under one model of their union (with ``adjacency``). After the new models of
        a round are made, linked models whose union scores every sample at least ``p_min``
        merge (:func:`_merge_models`): starting from one model, EM peels the samples it
        serves badly into new models a few at a time, and without merging two models of
        one side would stay two.
    unsorted_models : bool
        Whether the groups of ``initial_labels``' D (-1) of at least ``num_min`` samples start
        as models (the caller's groups); otherwise they start unsorted and face the tests of
        any new model.
    """
    p_min = check_fraction(p_min, "p_min")
    num_min = check_positive(num_min, "num_min", integer=True)
    max_rounds = check_positive(max_rounds, "max_rounds", integer=True)
    labels = _compact(np.asarray(initial_labels, dtype=int).copy())
    m = labels.size
    adjacency, distances = _checked_graph(adjacency, distances, m)
    outlier = np.zeros(m, dtype=bool)     # dropped for good by the cycle guard
    merged: set = set()                   # unions merged once (never merged again)
    rounds, stop = [], f"max_rounds ({max_rounds}) reached"
    probabilities = np.zeros((m, 0))
    for group in _groups(np.flatnonzero(labels < 0), adjacency):
        if group.size >= num_min and unsorted_models:  # an initial D group large enough
            labels[group] = labels.max() + 1
    # The initial models count as created: one dissolved and rebuilt from the same samples
    # is the create/remove cycle too.
    created = [frozenset(np.flatnonzero(labels == g).tolist())
               for g in range(int(labels.max()) + 1)]
    for _ in range(max_rounds):
        if not np.any(labels >= 0):
            raise TdmpError("model switching: no model left (every sample is an outlier); "
                            "lower p_min (or num_min, if above 2)")
        probabilities = np.asarray(e_step(labels), dtype=float)
        k = int(labels.max()) + 1
        if probabilities.shape != (m, k):
            raise TdmpError(f"model switching: E-step returned shape {probabilities.shape}, "
                            f"expected {(m, k)}")
        new, best_p, info = _assign(probabilities, outlier, p_min, num_min)
        unsorted = np.flatnonzero((new < 0) & ~outlier)
        _create_models(new, unsorted, best_p, outlier, created, info, p_min=p_min,
                       num_min=num_min, adjacency=adjacency, self_scores=self_scores,
                       distances=distances)
        if merge_scores is not None and adjacency is not None:
            _merge_models(new, adjacency, merge_scores, merged, info, p_min=p_min)
        _dissolve_shrunk(new, k, num_min, info)
        kept = set(new[new >= 0].tolist())
        info["removed"] = sum(1 for g in range(k) if g not in kept)
        new = _compact(new)
        info["outliers"] = int(np.sum(new < 0))
        info["labels"] = new.tolist()
        rounds.append(info)
        if np.array_equal(new, labels):
            stop = "converged (assignments unchanged)"
            break
        labels = new
    else:
        probabilities = np.asarray(e_step(labels), dtype=float)
    return EMResult(labels=labels, probabilities=probabilities, rounds=rounds,
                    stop_reason=stop)
