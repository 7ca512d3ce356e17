"""The paper's scenarios (the problem files in the repository's ``problems/``), by name:
:data:`SCENARIOS`, :func:`load_scenario` (a scenario's namespace), :func:`scenario_path`.
They are kept with the problem-file loader in :mod:`tdmp.problem.files`.
"""

from .files import SCENARIOS, load_scenario, problem_path, scenario_path

__all__ = ["SCENARIOS", "load_scenario", "problem_path", "scenario_path"]
