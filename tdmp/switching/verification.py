"""Model switching's checks after the fit: the domain-wide grid and the cells' certificates.

:func:`check_domain` rolls out every local model at every query of a dense grid over the
whole query domain and measures both selection rules (:mod:`tdmp.switching.selection`) on
it: the clearance of the movements each rule chooses, along the whole movement, and where the
two agree. The rule predictions use is the one the check holds for. :func:`certify_cells`
certifies each local model over its own cell (:mod:`tdmp.task.certificate`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..util.grid import query_grid
from .selection import LocalModels

__all__ = ["DomainCheck", "certify_cells", "check_domain"]


@dataclasses.dataclass(frozen=True)
class DomainCheck:
    """What the grid check over the whole domain found.

    Attributes
    ----------
    grid : ndarray, shape (G, k)
        The verification grid.
    selection : {"query", "checked"}
        The rule the check holds for, which predictions use: the query rule where asked for
        and it keeps the clearance on the whole grid, otherwise the checked one.
    agreement : float
        Share of the grid where the query rule picks the model the checked one picks.
    query_min_clearance, checked_min_clearance : float
        The smallest clearance on the grid with each rule.
    min_clearance : float
        That of the rule in effect; ``verified`` is whether it keeps the task's clearance.
    worst : int
        The grid query where the rule in effect comes closest.
    """

    grid: np.ndarray
    selection: str
    agreement: float
    query_min_clearance: float
    checked_min_clearance: float
    min_clearance: float
    verified: bool
    worst: int


def check_domain(local: LocalModels, estimator, problem, cost_scales: dict, resolution: int,
                 selection: str, report) -> DomainCheck:
    """Both selection rules over a ``resolution``-point grid of ``problem``'s query domain.

    Parameters
    ----------
    local : LocalModels
        The fitted local models.
    estimator : tdmp.ModelSwitching
        What the models' targets mean (its ``movement_parameters``).
    problem : Problem
    cost_scales : dict
        The task cost's scales (:func:`tdmp.refine.demo_cost.cost_normalisation`).
    resolution : int
        Grid points per query dimension.
    selection : {"query", "checked"}
        The rule asked for.
    report : tdmp.util.progress.Progress
        Gets one line with what the check found.
    """
    started = time.perf_counter()
    grid = query_grid(local.bounds, resolution)
    _, choice, clearance, every = local.by_check(grid, estimator, problem, cost_scales,
                                                 every=True)
    needed = problem.task.clearance
    by_query = local.by_query(grid)
    agreement = float(np.mean(by_query == choice))
    by_query_clearance = every[by_query, np.arange(len(grid))]
    query_min = float(by_query_clearance.min())
    # The query rule is used where it keeps the clearance on the whole grid; otherwise the
    # checked one, which the prediction then pays for with a rollout of every model.
    in_effect = "query" if selection == "query" and query_min >= needed else "checked"
    used = by_query_clearance if in_effect == "query" else clearance
    found = DomainCheck(grid=grid, selection=in_effect, agreement=agreement,
                        query_min_clearance=query_min,
                        checked_min_clearance=float(clearance.min()),
                        min_clearance=float(used.min()),
                        verified=bool(float(used.min()) >= needed),
                        worst=int(np.argmin(used)))
    fallback = (" (not kept by the query rule: predictions choose by checking every "
                "model)" if selection != in_effect else "")
    report.line(f"checked {len(grid)} grid queries over the whole domain: worst "
                f"clearance {float(clearance.min()):.4g} (needs {needed:g}; "
                f"{query_min:.4g} choosing by the query alone, the same model at "
                f"{100 * agreement:.1f} % of them){fallback}, "
                f"{time.perf_counter() - started:.1f} s")
    return found


def certify_cells(models, cells, grid: np.ndarray, choice: np.ndarray, max_boxes: int,
                  report) -> float:
    """Each local model's clearance certificate over its own cell; the share of ``grid``
    whose chosen model is certified on a cell that holds the query.

    Each model's certificate (:func:`tdmp.task.certificate.certify_clearance` on its
    cell's problem) is kept as its ``certificate_`` and ``certified_clearance_``. What is
    certified is each model over its cell; which model a query gets (``choice``, per grid
    query) is checked on the grid only (the selection's regions are not boxes).
    """
    from ..task.certificate import certify_clearance

    started = time.perf_counter()
    for g, model in enumerate(models):
        found = certify_clearance(model, max_boxes=max_boxes, seconds=None)
        model.certificate_ = found
        model.certified_clearance_ = found.bound if found.certified else None
        report.line(f"local model {g} over its cell: {found.describe()}")
    chosen_cells = np.stack(cells)[choice]                              # (G, k, 2)
    inside = np.all((grid >= chosen_cells[:, :, 0]) & (grid <= chosen_cells[:, :, 1]), axis=1)
    certified = np.array([m.certified_clearance_ is not None for m in models])
    share = float(np.mean(inside & certified[choice]))
    report.line(f"cell certificates: {int(certified.sum())} of {len(certified)}; "
                f"{100 * share:.1f} % of the grid's queries get a model certified on a cell "
                f"that holds them, {time.perf_counter() - started:.1f} s")
    return share
