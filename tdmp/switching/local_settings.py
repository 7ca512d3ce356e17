"""The settings of model switching's local task models, checked once.

:class:`tdmp.ModelSwitching` takes them as an estimator (``task_model``, scikit-learn's
meta-estimator convention), as a dict of its settings (model files, ``--param
task_model=...``), or in the older spelling ``task_options``; :func:`local_model_settings`
turns each into the keyword arguments every local :class:`tdmp.TaskOrientedRegression` is
built with.
"""

from __future__ import annotations

import warnings

from ..task.regression import TaskOrientedRegression
from ..util.params import check_setting_names, renamed_settings, user_stacklevel
from ..util.validation import TdmpError

__all__ = ["local_model_settings"]


def local_model_settings(beta: float, task_model, task_options):
    """The settings of every local TaskOrientedRegression, checked.

    Parameters
    ----------
    beta : float
        Model switching's own ``beta``: the local models' where ``task_model`` is not given.
    task_model : TaskOrientedRegression, dict or None
        The local models' estimator, or a dict of its settings.
    task_options : dict or None
        The older spelling (a ``FutureWarning``): keyword arguments of every local model.

    Returns
    -------
    task_model : TaskOrientedRegression or None
        ``task_model`` as an estimator (a copy, with the values as it validated them).
    task_options : dict or None
        ``task_options`` as validated values.
    settings : dict
        The keyword arguments of every local model.
    """
    if task_model is not None and task_options is not None:
        raise TdmpError("ModelSwitching: give the local models' settings as task_model "
                        "(a tdmp.TaskOrientedRegression) or task_options, not both")
    if task_options is not None:
        warnings.warn("ModelSwitching task_options is the older spelling; give "
                      "task_model=tdmp.TaskOrientedRegression(...) instead", FutureWarning,
                      stacklevel=user_stacklevel())
        if not isinstance(task_options, dict):
            raise TdmpError(f"ModelSwitching task_options: expected a dict of "
                            f"TaskOrientedRegression settings, got "
                            f"{type(task_options).__name__}")
        if "progress" in task_options:
            raise TdmpError("ModelSwitching task_options progress: give it as "
                            "ModelSwitching(progress=...)")
        try:
            checked = TaskOrientedRegression(beta=beta, **task_options)
        except TypeError as exc:
            raise TdmpError(f"ModelSwitching task_options: {exc}") from None
    elif task_model is None:
        checked = TaskOrientedRegression(beta=beta)
    elif isinstance(task_model, dict):
        check_setting_names(TaskOrientedRegression, task_model, "ModelSwitching task_model")
        checked = TaskOrientedRegression(**task_model)
    elif isinstance(task_model, TaskOrientedRegression):
        checked = task_model
    else:
        raise TdmpError(f"ModelSwitching task_model: expected a "
                        f"tdmp.TaskOrientedRegression, got {type(task_model).__name__}")
    # The values as TaskOrientedRegression validated them (plain floats and bools, not
    # numpy scalars or Fractions): model files store them as JSON.
    settings = checked.get_params()
    if "feasibility" not in settings["steps"]:
        raise TdmpError("ModelSwitching task_model steps: EM's task models run the "
                        "feasibility step (fixed kernels, bounded time); keep it")
    if task_options is not None:
        # an old spelling (``optimize_kernels``) under the name the model took it by
        renamed = renamed_settings(TaskOrientedRegression)
        options = {renamed.get(name, name): settings[renamed.get(name, name)]
                   for name in task_options}
        return None, options, {"beta": beta} | options
    if task_model is not None:
        model = TaskOrientedRegression(**settings)
        settings.pop("progress")
        return model, None, settings
    return None, None, {"beta": beta}
