"""What a fitted task-oriented model says of itself: its summary line and the search over N.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["KERNELS_HINT", "described_search", "short_reason", "task_model_summary"]

#: Where the advice on a failed ``parameters="kernels"`` fit begins in its message.
KERNELS_HINT = "; eq. 18 over the kernels moves"


def described_search(search: dict) -> str:
    """``kernel_search_`` in a few words: each N's final objective, or why it was not kept."""
    return ", ".join(f"N = {n}: {short_reason(v)}" if isinstance(v, str) else
                     f"N = {n}: {v:.4g}" for n, v in search.items())


def short_reason(found) -> str:
    """A candidate N's outcome in a few words: IPOPT's status, or why it was not kept."""
    text = str(found)
    status = re.search(r"IPOPT failed \((\w+)\)", text)
    if status:
        return f"IPOPT {status.group(1)}"
    return text if len(text) <= 80 else text[:77] + "..."


def task_model_summary(model) -> str:
    """The one-paragraph summary of a fitted task-oriented ``model``."""
    total = sum(r["seconds"] + r["build_seconds"] for r in model.rounds_)
    counts = model.solve_counts()
    qps, iterations = counts["qp_solves"], counts["ipopt_iterations"]
    phases = ", ".join(p["name"] for p in getattr(model, "phases_", []))
    return (f"task-oriented RBF with N = {model.n_kernels_} kernels, beta = {model.beta}, "
            f"{len(model.rounds_)} solve(s) ({qps} QPs, {iterations} IPOPT iterations"
            f"{'; phases ' + phases if phases else ''}), {total:.2f} s in the solvers; "
            f"minimum clearance {model.verified_min_clearance_:.4g} along the movements "
            f"of {len(model.verification_grid_)} grid queries (between their samples "
            f"too); "
            f"{_certificate_line(model)}{_task_goal_line(model)}"
            f"{_kernel_search_line(model)}")


def _task_goal_line(model) -> str:
    error = getattr(model, "task_goal_error_", None)
    if error is None:
        return ""
    # (set by a fit, which has its problem; a loaded model does not keep it)
    tolerance = model.problem_.task.cost.task_goal_tolerance
    if model.reaches_task_goal(model.problem_):
        kind = "the regressed end configuration moved onto it"
    elif tolerance is None:
        kind = "a term of the cost, not a constraint"
    else:
        kind = f"within task_goal_tolerance {tolerance:g}, a constraint of the fit"

    return (f"; the movements of the grid queries end {np.median(error):.3g} from the "
            f"task_goal at the median, {error.max():.3g} at most ({kind})")


def _kernel_search_line(model) -> str:
    search = getattr(model, "kernel_search_", {})
    if not search:
        return ""
    return (f"; eq. 18 over the kernels, N = {model.n_kernels_} kept of "
            f"{described_search(search)} (final "
            f"objectives), {getattr(model, 'fit_seconds_', 0.0):.1f} s in all")


def _certificate_line(model) -> str:
    found = getattr(model, "certificate_", None)
    return ("no clearance certificate (a model file from before certificates)"
            if found is None else found.describe())
