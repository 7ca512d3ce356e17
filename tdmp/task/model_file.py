"""A task-oriented model in a model file: its metadata beyond the network's, checked.

:class:`tdmp.TaskOrientedRegression`'s ``fitted_info`` and ``restore_fitted`` (the protocol
of :class:`tdmp.regression.base.Generaliser`'s model files) are these functions, beside the
RBF network's arrays that :class:`tdmp.regression.rbf.RBFNetwork` stores.
"""

from __future__ import annotations

import numpy as np

from ..util.validation import TdmpError, as_float_array

__all__ = ["certificate_from", "restore_task_fitted", "task_fitted_info"]


def task_fitted_info(model) -> dict:
    """A task-oriented ``model``'s fitted metadata (JSON)."""
    found = getattr(model, "certificate_", None)
    return {"verified": model.verified_, "kernels_optimised": model.kernels_optimised_,
            "verified_min_clearance": model.verified_min_clearance_,
            "rounds": model.rounds_, "phases": model.phases_,
            "cost_scales": model.cost_scales_,
            "certificate": None if found is None else found.to_json(),
            "grid_margin": getattr(model, "grid_margin_", 0.0),
            "kernel_search": {str(n): value for n, value in model.kernel_search_.items()}}


def restore_task_fitted(model, arrays: dict, info: dict) -> None:
    """Set a task-oriented ``model``'s own fitted attributes (beyond its network's) from a
    model file's ``arrays`` and ``info``, each checked (one line naming the field
    otherwise)."""
    model.collocation_queries_ = as_float_array(arrays["collocation_queries"],
                                               "collocation_queries", ndim=2)
    model.verification_grid_ = as_float_array(arrays["verification_grid"],
                                             "verification_grid", ndim=2)
    model.verified_ = bool(info["verified"])
    model.kernels_optimised_ = bool(info["kernels_optimised"])
    # null: a file that wrote non-finite numbers as null (before tdmp.util.io.to_json)
    value = info["verified_min_clearance"]
    model.verified_min_clearance_ = np.inf if value is None else float(value)
    model.rounds_ = [{key: (np.inf if v is None else v) for key, v in r.items()}
                    for r in info["rounds"]]
    model.phases_ = [{key: (-np.inf if v is None else v) for key, v in p.items()}
                    for p in info.get("phases", [])]
    model.cost_scales_ = dict(info["cost_scales"])
    saved = info.get("certificate")
    model.certificate_ = None if saved is None else certificate_from(saved)
    model.certified_clearance_ = (model.certificate_.bound
                                 if model.certificate_ is not None
                                 and model.certificate_.certified else None)
    model.grid_margin_ = float(info.get("grid_margin", 0.0))
    if "kernel_search" not in info:
        raise TdmpError("no kernel_search entry (task models of format 3 record it)")
    search = info["kernel_search"]
    if not isinstance(search, dict):
        raise TdmpError(f"kernel_search is a {type(search).__name__}, expected an object")
    model.kernel_search_ = {}
    for n, value in search.items():
        if not (isinstance(n, str) and n.isdigit() and 0 < int(n) <= 100_000):
            raise TdmpError(f"kernel_search: {n!r} is not a kernel count")
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise TdmpError(f"kernel_search[{n}]: expected a final objective or a reason, "
                            f"got {type(value).__name__}")
        model.kernel_search_[int(n)] = value if isinstance(value, str) else float(value)


def certificate_from(saved: dict):
    """A ClearanceCertificate from a model file's entry (non-finite numbers as null)."""
    from .certificate import ClearanceCertificate

    def number(value, missing):
        return missing if value is None else float(value)

    if not isinstance(saved, dict):
        raise TdmpError(f"certificate is a {type(saved).__name__}, expected an object")
    example = saved.get("counterexample")
    traced = saved.get("traced", [])
    if not isinstance(traced, list) or not all(isinstance(t, str) for t in traced):
        raise TdmpError("certificate traced: expected a list of strings")
    return ClearanceCertificate(
        certified=bool(saved["certified"]), bound=number(saved["bound"], -np.inf),
        required=number(saved["required"], 0.0),
        sampled_min=number(saved.get("sampled_min"), np.inf),
        boxes=int(saved.get("boxes", 0)), seconds=number(saved.get("seconds"), 0.0),
        counterexample=None if example is None else np.asarray(example, dtype=float),
        reason=str(saved.get("reason", "")), traced=tuple(traced))
