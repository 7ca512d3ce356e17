"""tdmp: task-oriented generalization of Dynamic Movement Primitives.

One DMP is learned per demonstration; a regression maps a query (task parameters) to DMP
weights; a task-oriented cost keeps generated movements feasible for unseen queries.
"""

from . import scenarios
from .dmp import DMP, RolloutMap
from .estimator import Generalizer, Generated, load_model, make_estimator
from .geometry import Circle, Ellipse, Obstacle, min_signed_distance
from .io import read_queries
from .kernel_regression import KernelRegression
from .kinematics import PlanarArm
from .model_switching import ModelSwitching
from .pi2 import PI2
from .planner import circle_path, line_path, min_jerk_profile, plan_demonstrations, plan_path
from .problem import Demonstrations, Problem, Task, load_problem
from .qp_refinement import QPRefinement, line_search
from .rbf_regression import RBFRegression
from .refinement import RefinedDemonstrations, make_refiner, refine_demonstrations
from .task_cost import TaskCost
from .task_regression import TaskOrientedRegression
from .validation import TdmpError

__all__ = [
    "DMP", "Circle", "Demonstrations", "Ellipse", "Generalizer", "Generated",
    "KernelRegression", "ModelSwitching", "Obstacle", "PI2", "PlanarArm", "Problem", "QPRefinement",
    "RBFRegression", "RefinedDemonstrations", "RolloutMap",
    "Task", "TaskCost", "TaskOrientedRegression", "TdmpError", "circle_path", "line_path",
    "line_search", "load_model", "load_problem", "make_estimator", "make_refiner",
    "min_jerk_profile", "min_signed_distance", "plan_demonstrations",
    "plan_path", "read_queries", "refine_demonstrations", "scenarios",
]
__version__ = "0.1.0"
