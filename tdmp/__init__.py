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
from .planner import circle_path, line_path, min_jerk_profile, plan_demonstrations, plan_path
from .problem import Demonstrations, Problem, Task, load_problem
from .rbf_regression import RBFRegression
from .task_cost import TaskCost
from .task_regression import TaskOrientedRegression
from .validation import TdmpError

__all__ = [
    "DMP", "Circle", "Demonstrations", "Ellipse", "Generalizer", "Generated",
    "KernelRegression", "Obstacle", "PlanarArm", "Problem", "RBFRegression", "RolloutMap",
    "Task", "TaskCost", "TaskOrientedRegression", "TdmpError", "circle_path", "line_path",
    "load_model", "load_problem",
    "make_estimator", "min_jerk_profile", "min_signed_distance", "plan_demonstrations",
    "plan_path", "read_queries", "scenarios",
]
__version__ = "0.1.0"
