"""What is to be generalised: the task, its demonstrations, its cost and constraints.

:mod:`.task` (:class:`Task`), :mod:`.demonstration_data` (:class:`Demonstrations`),
:mod:`.query_maps` (how the task's parts move with the query, declared), :mod:`.definition`
(:class:`Problem`), :mod:`.files` (problem files and the shipped scenarios by name),
:mod:`.feasibility` (what a task allows before anything is fitted), :mod:`.cost` (the task-oriented
cost of eqs. 17-18, :class:`TaskCost`), :mod:`.constraints` (obstacle-distance rows along a
movement), :mod:`.planner`, :mod:`.arm_planner` and :mod:`.demo_planner` (collision-free
demonstrations for a task), :mod:`.families` (generated problem families) and :mod:`.scenarios` (the
paper's scenarios, shipped with the package).
"""

from .definition import Problem
from .demonstration_data import Demonstrations
from .files import load_problem, load_problem_file
from .task import Task

__all__ = ["Demonstrations", "Problem", "Task", "load_problem", "load_problem_file"]
