"""A model-switching model in a model file: its arrays, its metadata, and their checks.

:class:`tdmp.ModelSwitching`'s ``fitted_arrays``, ``fitted_info`` and ``restore_fitted``
(the protocol of :class:`tdmp.regression.base.Generaliser`'s model files) are these
functions: the local task models are stored as ``model{g}_*`` arrays and their settings and
fitted metadata, each cell as ``cell{g}``.
"""

from __future__ import annotations

import numpy as np

from ..task.regression import TaskOrientedRegression
from ..util.validation import TdmpError, as_float_array, check_choice
from .em import EMResult

__all__ = ["checked_history", "restore_switching", "switching_arrays", "switching_info"]

_HISTORY_COUNTS = ("models", "nlp_solves", "qp_solves", "ipopt_iterations", "fits", "reused",
                   "lwr_fallbacks")


def checked_history(history) -> list[dict]:
    """``em_history`` as read from a model file: a list of rounds with numeric counts."""
    if not isinstance(history, list) or not all(isinstance(r, dict) for r in history):
        raise TdmpError("em_history is not a list of rounds")
    for i, entry in enumerate(history):
        for key in _HISTORY_COUNTS:
            if key in entry and (type(entry[key]) is not int or entry[key] < 0):
                raise TdmpError(f"em_history round {i}: {key} is not a count")
        for key in ("seconds", "fit_seconds"):
            if key in entry and (isinstance(entry[key], bool)
                                 or not isinstance(entry[key], (int, float))):
                raise TdmpError(f"em_history round {i}: {key} is not a number")
    return [dict(entry) for entry in history]


def switching_arrays(model) -> dict:
    """The fitted arrays of a model-switching ``model``, its local models' prefixed."""
    arrays = {"labels": model.labels_, "centers": model.centers_, "bounds": model.bounds_,
              "verification_grid": model.verification_grid_,
              "query_scale": model.query_scale_}
    for g, local in enumerate(model.models_):
        arrays[f"cell{g}"] = model.cells_[g]
        for key, value in local.fitted_arrays().items():
            arrays[f"model{g}_{key}"] = value
    return arrays


def switching_info(model) -> dict:
    """The fitted metadata of a model-switching ``model`` (JSON)."""
    return {"n_models": len(model.models_),
            "models": [{"params": m.model_params(), "fitted": m.fitted_info()}
                       for m in model.models_],
            "em_history": model.em_history_, "stop_reason": model.em_.stop_reason,
            "escalated": model.escalated_,
            "verified": model.verified_,
            "verified_min_clearance": model.verified_min_clearance_,
            "selection_in_effect": model.selection_,
            "selection_agreement": model.selection_agreement_,
            "query_selection_min_clearance": model.query_selection_min_clearance_,
            "checked_selection_min_clearance": model.checked_selection_min_clearance_,
            "certified_share": model.certified_share_,
            "fit_seconds": model.fit_seconds_}


def _restore_local_models(model, arrays, info) -> None:
    """The local task models and their cells, from ``model{g}_*`` and ``cell{g}``."""
    model.models_, model.cells_ = [], []
    for g, entry in enumerate(info["models"]):
        local = TaskOrientedRegression(**entry["params"])
        local.dmp_, local.times_ = model.dmp_, model.times_
        local.query_dim_, local.dim_ = model.query_dim_, model.dim_
        local.goal_regressed_ = model.goal_regressed_
        prefix = f"model{g}_"
        local.restore_fitted({key[len(prefix):]: value for key, value in arrays.items()
                              if key.startswith(prefix)}, entry["fitted"])
        model.models_.append(local)
        model.cells_.append(as_float_array(arrays[f"cell{g}"], f"cell{g}",
                                           shape=(model.query_dim_, 2)))
    if info.get("n_models", len(model.models_)) != len(model.models_) or not model.models_:
        raise TdmpError(f"n_models is {info.get('n_models')!r} but the file holds "
                        f"{len(model.models_)} model(s)")


def restore_switching(model, arrays: dict, info: dict, selections: tuple) -> None:
    """Set a model-switching ``model``'s fitted attributes from a model file's ``arrays``
    and ``info``, each checked (one line naming the field otherwise); ``selections`` are
    the selection rules a file may name."""
    labels = as_float_array(arrays["labels"], "labels", ndim=1)
    if np.any(labels != np.round(labels)) or np.any(labels < -1):
        raise TdmpError("labels: expected model indices (and -1 for outliers)")
    model.labels_ = labels.astype(int)
    model.outliers_ = np.flatnonzero(model.labels_ < 0)
    model.centers_ = as_float_array(arrays["centers"], "centers", ndim=2)
    model.bounds_ = as_float_array(arrays["bounds"], "bounds", shape=(model.query_dim_, 2))
    if np.any(model.bounds_[:, 0] >= model.bounds_[:, 1]):
        raise TdmpError("bounds: a low end is not below its high end")
    if not isinstance(info.get("models"), list) or model.centers_.shape != (
            len(info["models"]), model.query_dim_):
        raise TdmpError(f"centers have shape {model.centers_.shape}, expected one "
                        f"{model.query_dim_}-D center per model")
    model.verification_grid_ = np.asarray(arrays["verification_grid"], dtype=float)
    # a file from before the query selection: plain normalised distances
    model.query_scale_ = (as_float_array(arrays["query_scale"], "query_scale",
                                         shape=(model.query_dim_,))
                          if "query_scale" in arrays else np.ones(model.query_dim_))
    _restore_local_models(model, arrays, info)
    if model.labels_.size and model.labels_.max() >= len(model.models_):
        raise TdmpError("labels name a model the file does not hold")
    if "em_history" not in info:
        raise TdmpError("a model-switching model from an older tdmp (no EM history, "
                        "which the M-step choice added); refit it")
    model.em_history_ = checked_history(info["em_history"])
    escalated = info.get("escalated")
    if not isinstance(escalated, list) or not all(
            type(g) is int and 0 <= g < len(info["models"]) for g in escalated):
        raise TdmpError("escalated is not a list of model indices")
    model.escalated_ = escalated
    if not isinstance(info["stop_reason"], str):
        raise TdmpError("stop_reason is not a string")
    model.em_ = EMResult(labels=model.labels_, probabilities=np.zeros((0, 0)),
                         rounds=model.em_history_, stop_reason=info["stop_reason"])
    model.verified_ = bool(info["verified"])
    model.verified_min_clearance_ = float(info["verified_min_clearance"])
    # a file from before the query rule was checked: the checked rule it was fitted with
    model.selection_ = check_choice(info.get("selection_in_effect", "checked"), selections,
                                    "selection_in_effect")
    model.checked_selection_min_clearance_ = float(info.get(
        "checked_selection_min_clearance", model.verified_min_clearance_))
    share = info.get("certified_share")
    model.certified_share_ = None if share is None else float(share)
    model.selection_agreement_ = float(info.get("selection_agreement", np.nan))
    model.query_selection_min_clearance_ = float(
        info.get("query_selection_min_clearance", np.nan))
    model.fit_seconds_ = dict(info["fit_seconds"])
