"""tdmp: task-oriented generalization of Dynamic Movement Primitives.

One DMP is learned per demonstration; a regression maps a query (task parameters) to DMP
weights; a task-oriented cost keeps generated movements feasible for unseen queries.

The public names below are imported on first use (PEP 562), so ``import tdmp`` and the
command line's ``--help`` do not pay for CasADi, OSQP and scipy until a solver is needed.
"""

from __future__ import annotations

import importlib

#: Public name -> the module that defines it.
_EXPORTS = {
    "DMP": "dmp", "RolloutMap": "dmp",
    "Generalizer": "estimator", "Generated": "estimator",
    "load_model": "models", "make_estimator": "models",
    "Circle": "geometry", "Ellipse": "geometry", "Obstacle": "geometry",
    "Sphere": "geometry", "Box": "geometry",
    "min_signed_distance": "geometry",
    "read_queries": "io",
    "KernelRegression": "kernel_regression",
    "PlanarArm": "kinematics", "SerialArm": "serial_arm",
    "InverseKinematicsGoal": "serial_arm",
    "ModelSwitching": "model_switching",
    "PI2": "pi2",
    "circle_path": "planner", "line_path": "planner", "min_jerk_profile": "planner",
    "plan_arm_path": "planner",
    "plan_demonstrations": "planner", "plan_path": "planner",
    "Demonstrations": "problem", "Problem": "problem", "Task": "problem",
    "load_problem": "problem", "load_problem_file": "problem",
    "QPRefinement": "qp_refinement", "line_search": "qp_refinement",
    "RBFRegression": "rbf_regression",
    "RefinedDemonstrations": "refinement", "make_refiner": "refinement",
    "refine_demonstrations": "refinement",
    "TaskCost": "task_cost",
    "TaskOrientedRegression": "task_regression",
    "TdmpError": "validation",
}
_SUBMODULES = ("scenarios", "families", "experiments", "robots")

__all__ = sorted([*_EXPORTS, "scenarios"])
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module 'tdmp' has no attribute {name!r}")
    globals()[name] = value   # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))
