"""tdmp: task-oriented generalization of Dynamic Movement Primitives.

One DMP is learned per demonstration; a regression maps a query (task parameters) to DMP
weights; a task-oriented cost keeps generated movements feasible for unseen queries.

The public names below are imported on first use (PEP 562), so ``import tdmp`` and the
command line's ``--help`` do not pay for CasADi, OSQP and scipy until a solver is needed;
editors and type checkers read them from the ``TYPE_CHECKING`` imports, which name where
each is defined.
They live in subpackages stacked in layers (``util`` at the bottom, ``app`` at the top);
docs/architecture.md has the order, which tests/test_structure.py enforces.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import TYPE_CHECKING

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
    "regression.base": ["Generaliser"],
    "regression.generated": ["Generated", "Prediction"],
    "regression.kernel": ["KernelRegression"],
    "regression.rbf": ["RBFRegression"],
    "refine.demo_cost": ["RefinementResult"],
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

if TYPE_CHECKING:
    # What the lazy exports resolve to, for editors and type checkers (``X as X``: a
    # re-export; a test keeps this list and _MODULE_EXPORTS equal). At run time
    # __getattr__ imports each on first use.
    from . import pose as pose
    from . import robots as robots
    from .app import experiments as experiments
    from .app import plotting as plotting
    from .dmp import DMP as DMP
    from .dmp import RolloutMap as RolloutMap
    from .geometry.distances import min_signed_distance as min_signed_distance
    from .geometry.ellipse import Ellipse as Ellipse
    from .geometry.shapes import Box as Box
    from .geometry.shapes import Capsule as Capsule
    from .geometry.shapes import Circle as Circle
    from .geometry.shapes import Obstacle as Obstacle
    from .geometry.shapes import Sphere as Sphere
    from .models import load_model as load_model
    from .models import make_estimator as make_estimator
    from .online import Executor as Executor
    from .online import OrientationExecutor as OrientationExecutor
    from .online import State as State
    from .pose.cartesian_dmp import CartesianDMP as CartesianDMP
    from .pose.quaternion_dmp import QuaternionDMP as QuaternionDMP
    from .problem import families as families
    from .problem import scenarios as scenarios
    from .problem.arm_planner import plan_arm_path as plan_arm_path
    from .problem.cost import Arrival as Arrival
    from .problem.cost import TaskCost as TaskCost
    from .problem.definition import Problem as Problem
    from .problem.demo_planner import plan_demonstrations as plan_demonstrations
    from .problem.demonstration_data import Demonstrations as Demonstrations
    from .problem.files import load_problem as load_problem
    from .problem.files import load_problem_file as load_problem_file
    from .problem.planner import circle_path as circle_path
    from .problem.planner import line_path as line_path
    from .problem.planner import min_jerk_profile as min_jerk_profile
    from .problem.planner import plan_path as plan_path
    from .problem.query_maps import AffineMap as AffineMap
    from .problem.query_maps import AffineObstacle as AffineObstacle
    from .problem.query_maps import Lipschitz as Lipschitz
    from .problem.recordings import read_recordings as read_recordings
    from .problem.task import Task as Task
    from .refine.demo_cost import RefinementResult as RefinementResult
    from .refine.demonstrations import RefinedDemonstrations as RefinedDemonstrations
    from .refine.demonstrations import make_refiner as make_refiner
    from .refine.demonstrations import refine_demonstrations as refine_demonstrations
    from .refine.pi2 import PI2 as PI2
    from .refine.qp import QPRefinement as QPRefinement
    from .refine.qp import line_search as line_search
    from .regression.base import Generaliser as Generaliser
    from .regression.generated import Generated as Generated
    from .regression.generated import Prediction as Prediction
    from .regression.kernel import KernelRegression as KernelRegression
    from .regression.rbf import RBFRegression as RBFRegression
    from .robots.planar_arm import PlanarArm as PlanarArm
    from .robots.serial_arm import InverseKinematicsGoal as InverseKinematicsGoal
    from .robots.serial_arm import SerialArm as SerialArm
    from .switching.em import EMResult as EMResult
    from .switching.model_switching import ModelSwitching as ModelSwitching
    from .task.certificate import ClearanceCertificate as ClearanceCertificate
    from .task.certificate import certify_clearance as certify_clearance
    from .task.regression import TaskOrientedRegression as TaskOrientedRegression
    from .util.io import read_queries as read_queries
    from .util.validation import ClearanceWarning as ClearanceWarning
    from .util.validation import DemonstrationWarning as DemonstrationWarning
    from .util.validation import ExtrapolationWarning as ExtrapolationWarning
    from .util.validation import TdmpError as TdmpError


#: Old public names (US spellings) -> their names now, served with a FutureWarning.
_RENAMED = {"Generalizer": "Generaliser"}


def __getattr__(name: str):
    if name in _RENAMED:
        from .util.params import warn_renamed

        warn_renamed("tdmp", name, _RENAMED[name])
        return __getattr__(_RENAMED[name])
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
