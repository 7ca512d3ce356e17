"""The generalisers by name: ``make_estimator``, ``load_model`` and ``method_names``.

This module sits above every generaliser (they import :mod:`tdmp.regression.base`, their base, and
nothing here), so that naming them by their command-line names needs no import cycle.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np

from .dmp import DMP
from .regression.base import MODEL_FORMAT, MODEL_VERSION, Generalizer
from .regression.kernel import KernelRegression
from .regression.orientation import OrientationRegression
from .regression.rbf import RBFRegression
from .switching.model_switching import ModelSwitching
from .task.regression import TaskOrientedRegression
from .util.io import check_input_file, from_json
from .util.params import check_setting_names
from .util.validation import TdmpError, as_float_array, as_path, exception_line

__all__ = ["GENERALIZERS", "load_model", "make_estimator", "method_names"]

#: Command-line name -> generaliser class.
GENERALIZERS = {cls.method: cls for cls in (KernelRegression, RBFRegression,
                                            TaskOrientedRegression, ModelSwitching)}


def method_names() -> tuple[str, ...]:
    """Command-line names of the available generalisers."""
    return tuple(GENERALIZERS)


def make_estimator(method: str, *, random_state: int = 0, **params) -> Generalizer:
    """A generaliser by its command-line name (``kr``, ``lwr``, ``task``, ``switching``).

    ``params`` are its keyword settings (unknown ones are an error); ``random_state`` goes to
    estimators that sample, the deterministic ones ignore it.
    """
    methods = GENERALIZERS
    if method not in methods:
        raise TdmpError(f"unknown method {method!r}; known: {', '.join(methods)}")
    cls = methods[method]
    check_setting_names(cls, params, method)
    if "random_state" in cls._param_names():
        params = {"random_state": random_state} | params
    return cls(**params)


def load_model(path) -> Generalizer:
    """Read a model file written by :meth:`Generalizer.save`.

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
    if type(meta.get("version")) is not int or meta.get("version") != MODEL_VERSION:
        raise TdmpError(f"{path}: model format version {meta.get('version')!r}, this tdmp "
                        f"reads version {MODEL_VERSION}; refit the model")
    methods = GENERALIZERS
    method = meta.get("method")
    cls = methods.get(method) if isinstance(method, str) else None
    if cls is None:
        raise TdmpError(f"{path}: unknown method {meta.get('method')!r}")
    try:
        params = dict(meta["params"])
        if "seed" in params and "random_state" not in params:
            params["random_state"] = params.pop("seed")   # the name in tdmp 0.1's files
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
        model._restore(arrays, info)
        model._check_restored()
        model.orientation_ = None
        if "orientation" in meta:
            model.orientation_ = OrientationRegression.restore(
                meta["orientation"], orientation_arrays, model,
                {kind.method: kind for kind in (KernelRegression, RBFRegression)})
    except TdmpError as exc:
        raise TdmpError(f"{path}: corrupt model file ({exc})") from None
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:  # fields of the wrong type fail in many ways inside a restore
        raise TdmpError(f"{path}: corrupt model file ({exception_line(exc)})") from None
    return model

