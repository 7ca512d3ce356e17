"""The generalisers by name: ``make_estimator``, ``load_model`` and ``method_names``.

This module sits above every generaliser (they import :mod:`tdmp.regression.base`, their base, and
nothing here), so that naming them by their command-line names needs no import cycle.
"""

from __future__ import annotations

import copy
import json
import zipfile
from collections.abc import Mapping

import numpy as np

from .dmp import DMP
from .regression.base import Generaliser
from .regression.model_file import MODEL_FORMAT, MODEL_VERSION, READABLE_VERSIONS, model_digest
from .util.io import check_input_file, from_json
from .util.names import GENERALISER_NAMES
from .util.params import check_setting_names, old_module_names
from .util.validation import TdmpError, as_float_array, as_path, exception_line

__all__ = ["GENERALISERS", "generaliser_class", "load_model", "make_estimator",
           "method_names"]


def generaliser_class(method: str) -> type:
    """The generaliser class of a command-line name, its module imported only now.

    One import per method: a KR or LWR fit (or a KR model read back) in a fresh process does
    not pay for CasADi, OSQP and quadprog, which only the task-oriented fit and model
    switching use (docs/benchmarks.md, cold start).
    """
    if method == "kr":
        from .regression.kernel import KernelRegression as cls
    elif method == "lwr":
        from .regression.rbf import RBFRegression as cls
    elif method == "task":
        from .task.regression import TaskOrientedRegression as cls
    elif method == "switching":
        from .switching.model_switching import ModelSwitching as cls
    else:
        raise TdmpError(f"unknown method {method!r}; known: {', '.join(GENERALISER_NAMES)}")
    return cls


class _Generalisers(Mapping):
    """Command-line name -> generaliser class, each class imported when it is looked up."""

    def __getitem__(self, method):
        if method not in GENERALISER_NAMES:
            raise KeyError(method)
        return generaliser_class(method)

    def __iter__(self):
        return iter(GENERALISER_NAMES)

    def __len__(self):
        return len(GENERALISER_NAMES)


#: Command-line name -> generaliser class (a mapping that imports a class when it is read).
GENERALISERS = _Generalisers()


def method_names() -> tuple[str, ...]:
    """Command-line names of the available generalisers."""
    return GENERALISER_NAMES


def make_estimator(method: str, *, random_state: int = 0, progress: bool = False,
                   **params) -> Generaliser:
    """A generaliser by its command-line name (``kr``, ``lwr``, ``task``, ``switching``).

    ``params`` are its keyword settings (unknown ones are an error); ``random_state`` goes to
    estimators that sample and ``progress`` to those whose fits take seconds (``task``,
    ``switching``); the others ignore them.
    """
    cls = generaliser_class(method)
    check_setting_names(cls, params, method)
    names = cls._param_names()
    if "random_state" in names:
        params = {"random_state": random_state} | params
    if "progress" in names:
        params = {"progress": progress} | params
    return cls(**params)


def migrated(meta: dict) -> dict:
    """A model file's metadata brought to the current version (:data:`MODEL_VERSION`), one
    version at a time; the file itself is left as it is.

    * 1 -> 2: nothing to change in the fields (version 2 added the digest, which a file of
      version 1 does not have and is not asked for).
    * 2 -> 3: task models gain ``kernel_search``, empty: ``parameters="kernels"``, the only
      fit that searches N, came with version 3.
    * 3 -> 4: task models (model switching's local ones too) gain
      ``end_configuration="regressed"``: before version 4 an arm's regressed end
      configuration was rolled out as regressed (the default is now ``"reach"``).
    * 4 -> 5: the settings and fitted fields spelt the US way take their new names
      (:data:`RENAMED_FIELDS`), wherever they stand in the metadata.
    """
    if meta.get("version", MODEL_VERSION) >= MODEL_VERSION:
        return meta
    meta = copy.deepcopy(meta)
    fitted = meta.get("fitted")
    task_infos = []
    if isinstance(fitted, dict):
        if meta.get("method") == "task":
            task_infos.append(fitted)
        elif meta.get("method") == "switching" and isinstance(fitted.get("models"), list):
            task_infos += [entry.get("fitted") for entry in fitted["models"]
                           if isinstance(entry, dict)]
    if meta.get("version", 1) < 3:
        for info in task_infos:
            if isinstance(info, dict):
                info.setdefault("kernel_search", {})
    if meta.get("version", 1) < 4:
        _regressed_end_configurations(meta)
    if meta.get("version", 1) < 5:
        meta = _renamed_fields(meta)
    meta["version"] = MODEL_VERSION
    return meta


#: Version 4 -> 5: metadata keys (settings, fitted fields) renamed for one spelling.
RENAMED_FIELDS = {"optimize_kernels": "optimise_kernels",
                  "kernels_optimized": "kernels_optimised", "optimize": "optimise",
                  "regularization": "regularisation"}


def _renamed_fields(value):
    """``value`` (a model file's metadata, or a part of it) with every key of
    :data:`RENAMED_FIELDS`, at any depth, under its new name."""
    if isinstance(value, dict):
        return {RENAMED_FIELDS.get(key, key): _renamed_fields(item)
                for key, item in value.items()}
    if isinstance(value, list):
        return [_renamed_fields(item) for item in value]
    return value


def _regressed_end_configurations(meta: dict) -> None:
    """Version 3 -> 4: ``end_configuration="regressed"`` in the settings of a task model
    and of model switching's local models (as they were fitted)."""
    params = meta.get("params")
    if not isinstance(params, dict):
        return
    if meta.get("method") == "task":
        params.setdefault("end_configuration", "regressed")
    elif meta.get("method") == "switching":
        if isinstance(params.get("task_options"), dict):
            params["task_options"].setdefault("end_configuration", "regressed")
        elif isinstance(params.get("task_model"), dict):
            params["task_model"].setdefault("end_configuration", "regressed")
        elif params.get("task_model") is None and params.get("task_options") is None:
            params["task_model"] = {"beta": params.get("beta", 0.1),
                                    "end_configuration": "regressed"}
    fitted = meta.get("fitted")
    if meta.get("method") == "switching" and isinstance(fitted, dict) and isinstance(
            fitted.get("models"), list):
        for entry in fitted["models"]:
            if isinstance(entry, dict) and isinstance(entry.get("params"), dict):
                entry["params"].setdefault("end_configuration", "regressed")


def load_model(path) -> Generaliser:
    """Read a model file written by :meth:`Generaliser.save`.

    Raises
    ------
    TdmpError
        If the file is missing, not a tdmp model, of another format version, or corrupt.
    """
    path = as_path(path, "model file")
    check_input_file(path, "a model file (.npz)", missing="no such model file")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise TdmpError(f"{path}: not a tdmp model file (no 'meta' entry)")
            try:
                meta = from_json(json.loads(str(data["meta"])))
            except RecursionError:
                raise TdmpError(f"{path}: corrupt model file (its metadata is nested too "
                                f"deep to read)") from None
            stored = {key: data[key] for key in data.files if key != "meta"}
            arrays = {key[len("fitted_"):]: data[key] for key in data.files
                      if key.startswith("fitted_")}
            orientation_arrays = {key[len("orientation_"):]: data[key] for key in data.files
                                  if key.startswith("orientation_")}
            times = data["times"] if "times" in data.files else None
    except TdmpError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise TdmpError(f"{path}: not a readable model file ({type(exc).__name__})") from None
    except MemoryError:
        raise TdmpError(f"{path}: corrupt model file (an array in it claims more memory than "
                        f"there is)") from None
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        raise TdmpError(f"{path}: not a tdmp model file")
    if meta.get("version") is not None and type(meta.get("version")) is not int:
        raise TdmpError(f"{path}: model format version {meta.get('version')!r} is not an "
                        f"integer; refit the model")
    if type(meta.get("version")) is not int or meta.get("version") not in READABLE_VERSIONS:
        raise TdmpError(f"{path}: model format version {meta.get('version')!r}, this tdmp "
                        f"reads versions {', '.join(map(str, READABLE_VERSIONS))}; refit the "
                        f"model")
    if meta["version"] >= 2 and meta.get("digest") != model_digest(meta, stored):
        # its fitted arrays or metadata were changed after it was written: the claims it
        # carries (verified and certified clearances, the model switching's rule) are of
        # another model
        raise TdmpError(f"{path}: edited after it was written (its content does not match "
                        f"its digest), so its claims (a verified or certified clearance) do "
                        f"not hold for it; refit the model")
    meta = migrated(meta)
    method = meta.get("method")
    if not isinstance(method, str) or method not in GENERALISER_NAMES:
        raise TdmpError(f"{path}: unknown method {meta.get('method')!r}")
    cls = generaliser_class(method)
    try:
        params = dict(meta["params"])
        if "seed" in params and "random_state" not in params:
            params["random_state"] = params.pop("seed")   # the name in tdmp 0.1's files
        if params.get("task_options") is not None and "task_model" not in params:
            # model switching's local settings before task_model: the same local models
            params["task_model"] = {"beta": params.get("beta", 0.1)} | params.pop(
                "task_options")
        model = cls(**params)
        model.dmp_ = DMP(**meta["dmp"])
        if times is None:
            raise TdmpError("no 'times' entry")
        model.times_ = as_float_array(times, "times", ndim=1)
        for key in ("query_dim", "dim"):
            if type(meta[key]) is not int:
                raise TdmpError(f"{key} is {meta[key]!r}, expected an integer")
        model.query_dim_ = meta["query_dim"]
        model.dim_ = meta["dim"]
        if not (1 <= model.query_dim_ <= 1000 and 1 <= model.dim_ <= 1000):
            raise TdmpError(f"dimensions {model.dim_} (DMP) and {model.query_dim_} (query) "
                            f"must be within 1..1000")
        model.goal_regressed_ = bool(meta["goal_regressed"])
        info = meta.get("fitted", {})
        if not isinstance(info, dict):
            raise TdmpError(f"'fitted' is a {type(info).__name__}, expected an object")
        model.restore_fitted(arrays, info)
        model.check_restored()
        model.orientation_ = None
        if "orientation" in meta:
            from .regression.orientation import OrientationRegression

            model.orientation_ = OrientationRegression.restore(
                meta["orientation"], orientation_arrays, model,
                {name: generaliser_class(name) for name in ("kr", "lwr")})
    except TdmpError as exc:
        raise TdmpError(f"{path}: corrupt model file ({exc})") from None
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # fields of the wrong type fail in many ways inside a restore
        raise TdmpError(f"{path}: corrupt model file ({exception_line(exc)})") from None
    return model

#: The old (US) spellings, still served with a FutureWarning.
__getattr__ = old_module_names(__name__, {"GENERALIZERS": "GENERALISERS",
                                          "generalizer_class": "generaliser_class"})
