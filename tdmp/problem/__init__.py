"""What is to be generalised: the task, its demonstrations, its cost and constraints.

:mod:`.definition` (:class:`Task`, :class:`Demonstrations`, :class:`Problem`, the problem-file
loaders), :mod:`.cost` (the task-oriented cost of eqs. 17-18, :class:`TaskCost`),
:mod:`.constraints` (obstacle-distance rows along a movement), :mod:`.planner` (collision-free
demonstrations for a task), :mod:`.families` (generated problem families) and
:mod:`.scenarios` (the paper's scenarios, shipped with the package).
"""

from .definition import Demonstrations, Problem, Task, load_problem, load_problem_file

__all__ = ["Demonstrations", "Problem", "Task", "load_problem", "load_problem_file"]
