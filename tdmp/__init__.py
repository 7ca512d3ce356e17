"""tdmp: task-oriented generalization of Dynamic Movement Primitives.

One DMP is learned per demonstration; a regression maps a query (task parameters) to DMP
weights; a task-oriented cost keeps generated movements feasible for unseen queries.
"""

from .dmp import DMP, RolloutMap
from .geometry import Circle, Ellipse, Obstacle, min_signed_distance
from .io import read_queries
from .kinematics import PlanarArm
from .planner import circle_path, line_path, min_jerk_profile, plan_demonstrations, plan_path
from .problem import Demonstrations, Problem, Task, load_problem
from .validation import TdmpError

__all__ = [
    "DMP", "Circle", "Demonstrations", "Ellipse", "Obstacle", "PlanarArm", "Problem",
    "RolloutMap", "Task", "TdmpError", "circle_path", "line_path", "load_problem",
    "min_jerk_profile", "min_signed_distance", "plan_demonstrations", "plan_path",
    "read_queries",
]
__version__ = "0.1.0"
