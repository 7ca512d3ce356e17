"""tdmp: task-oriented generalization of Dynamic Movement Primitives.

One DMP is learned per demonstration; a regression maps a query (task parameters) to DMP
weights; a task-oriented cost keeps generated movements feasible for unseen queries.

The public names below are imported on first use (PEP 562), so ``import tdmp`` and the
command line's ``--help`` do not pay for CasADi, OSQP and scipy until a solver is needed.
They live in subpackages stacked in layers (``util`` at the bottom, ``app`` at the top);
docs/architecture.md has the order, which tests/test_structure.py enforces.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

#: Module -> the public names it defines (what users call and the results they get back).
_MODULE_EXPORTS = {
    "dmp": ["DMP", "RolloutMap"],
    "online": ["Executor", "OrientationExecutor", "State"],
    "geometry.shapes": ["Box", "Capsule", "Circle", "Obstacle", "Sphere"],
    "geometry.ellipse": ["Ellipse"],
    "geometry.distances": ["min_signed_distance"],
    "pose.cartesian_dmp": ["CartesianDMP"],
    "pose.quaternion_dmp": ["QuaternionDMP"],
    "robots.planar_arm": ["PlanarArm"],
    "robots.serial_arm": ["InverseKinematicsGoal", "SerialArm"],
    "problem.definition": ["Problem"],
    "problem.task": ["Task"],
    "problem.demonstration_data": ["Demonstrations"],
    "problem.query_maps": ["AffineMap", "AffineObstacle", "Lipschitz"],
    "problem.files": ["load_problem", "load_problem_file"],
    "problem.recordings": ["read_recordings"],
    "problem.cost": ["Arrival", "TaskCost"],
    "problem.planner": ["circle_path", "line_path", "min_jerk_profile", "plan_path"],
    "problem.arm_planner": ["plan_arm_path"],
    "problem.demo_planner": ["plan_demonstrations"],
    "regression.base": ["Generalizer"],
    "regression.generated": ["Generated", "Prediction"],
    "regression.kernel": ["KernelRegression"],
    "regression.rbf": ["RBFRegression"],
    "refine.cost": ["RefinementResult"],
    "refine.qp": ["QPRefinement", "line_search"],
    "refine.pi2": ["PI2"],
    "refine.demonstrations": ["RefinedDemonstrations", "make_refiner", "refine_demonstrations"],
    "task.regression": ["TaskOrientedRegression"],
    "task.certificate": ["ClearanceCertificate", "certify_clearance"],
    "switching.em": ["EMResult"],
    "switching.model_switching": ["ModelSwitching"],
    "models": ["load_model", "make_estimator"],
    "util.io": ["read_queries"],
    "util.validation": ["ClearanceWarning", "DemonstrationWarning", "ExtrapolationWarning",
                        "TdmpError"],
}
#: Public name -> the module that defines it.
_EXPORTS = {name: module for module, names in _MODULE_EXPORTS.items() for name in names}
#: Public submodule name -> where it lives.
_SUBMODULES = {"scenarios": "problem.scenarios", "families": "problem.families",
               "experiments": "app.experiments", "robots": "robots", "plotting": "app.plotting",
               "pose": "pose"}


class _PublicSubmoduleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Makes ``import tdmp.plotting`` (and the other public submodule names) import the module
    where it lives, so that ``from tdmp.families import problem_family`` keeps working."""

    def find_spec(self, fullname, path=None, target=None):
        short = fullname[len(__name__) + 1:] if fullname.startswith(__name__ + ".") else ""
        if _SUBMODULES.get(short, short) != short:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return importlib.import_module(f"{__name__}.{_SUBMODULES[spec.name.rsplit('.', 1)[1]]}")

    def exec_module(self, module):
        pass   # the real module ran when create_module imported it


if not any(isinstance(finder, _PublicSubmoduleFinder) for finder in sys.meta_path):
    sys.meta_path.append(_PublicSubmoduleFinder())

__all__ = sorted([*_EXPORTS, "scenarios"])


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    elif name == "__version__":
        from importlib.metadata import version

        value = version("tdmp")   # pyproject.toml holds the one version number
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{_SUBMODULES[name]}")
    else:
        raise AttributeError(f"module 'tdmp' has no attribute {name!r}")
    globals()[name] = value   # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))
