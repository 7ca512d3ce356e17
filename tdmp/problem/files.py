"""Where problems come from: problem files, and the paper's scenarios shipped with tdmp.

A problem file is a Python file that defines a module-level ``problem``; :func:`load_problem`
executes it with :func:`runpy.run_path` semantics (``__file__`` is set). Every command and
:func:`load_problem` also take a shipped scenario's name (``"irregular"``): the problem files of
the repository's ``problems/``, which a plain install ships as ``tdmp/problems/`` (in a source
checkout they are the ``problems/`` folder beside ``tdmp/``).
"""

from __future__ import annotations

import os
import runpy
import warnings
import zipfile
from pathlib import Path

import numpy as np

from ..util.io import check_input_file
from ..util.validation import TdmpError, as_path, exception_line
from .definition import Problem

__all__ = ["SCENARIOS", "load_problem", "load_problem_file", "load_scenario", "problem_path",
           "scenario_path"]

#: Scenario name -> the paper's figures it reproduces.
SCENARIOS = {
    "singular_obstacle": "Figs. 1, 6: obstacle on the line to the goals, singular query 0",
    "boundary": "Fig. 2: regular training queries, tests near the boundary",
    "irregular": "Fig. 3: irregularly spaced training queries",
    "ellipse_outlier": "Figs. 4, 5: 2-D query (goal x, ellipse half-width), one outlier demo",
    "arm_approach": "Figs. 7, 8: two-link arm, joint-space DMP, task-space goal query",
    "arm_circles": "Figs. 9, 10: two-link arm drawing circles, radius query",
    "several_obstacles": "Fig. 11: 1-D goal query, several obstacles",
    "crossing_demos": "refinement: straight-line demonstrations that cut through the obstacle",
    "rectangle_wall": "planar rectangle (tdmp.Box in the plane): a turned wall on the way",
    "point_post": "3-D point task: past a slanted post (capsule) and a turned box, 2-D query",
    "pillar_3d": "3-D point task past a pillar too tall to pass over: a singular query in space",
    "pose_pour": "Cartesian pose task: a cup carried over a sphere and tipped to pour; the "
                 "goal orientation depends on the 2-D query",
    "panda_table": "Franka Panda (tdmp[robots]): targets on a table past a sphere, whole arm",
    "panda_shelf": "Franka Panda (tdmp[robots]): reaching into a shelf of boxes, whole arm",
    "panda_post": "Franka Panda (tdmp[robots]): targets behind a post, passed left or right "
                  "(singular query 0), whole arm",
    "panda_grasp": "Franka Panda (tdmp[robots]): a pose goal, the hand turned by the query "
                   "about the vertical (inverse kinematics of position and orientation)",
}

#: The folder of the tdmp package (this module is in its problem/ subpackage).
_PACKAGE = Path(__file__).resolve().parent.parent


def scenario_path(name: str) -> Path:
    """Path of scenario ``name``'s problem file."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise TdmpError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    for folder in (_PACKAGE / "problems", _PACKAGE.parent / "problems"):
        candidate = folder / f"{name}.py"
        if candidate.is_file():
            return candidate
    raise TdmpError(f"scenario {name!r}: problem file not found in the installation; "
                    f"reinstall tdmp")


def problem_path(value) -> Path:
    """A problem argument as a path: the file itself where it exists, otherwise the shipped
    scenario of that name (``"irregular"``), as every command and :func:`tdmp.load_problem`
    take it.

    Raises
    ------
    TdmpError
        For a bare name that is neither a file nor a scenario (naming the known ones).
    """
    text = os.fspath(value) if isinstance(value, (str, os.PathLike)) else None
    if text is None:
        raise TdmpError(f"problem file: expected a path or a scenario name, got "
                        f"{type(value).__name__}")
    try:
        if Path(text).exists():
            return Path(text)
    except OSError:      # unreadable: loading it says so, with the file's name
        return Path(text)
    if text in SCENARIOS:
        return scenario_path(text)
    if os.sep not in text and "/" not in text and not Path(text).suffix:
        raise TdmpError(f"{text}: no such problem file, nor a shipped scenario (known: "
                        f"{', '.join(SCENARIOS)})")
    return Path(text)


def load_scenario(name: str) -> dict:
    """Scenario ``name``'s problem file, executed once: its namespace, with ``problem``,
    ``TEST_QUERIES`` and ``make_demonstrations`` (see ``docs/contract.md``)."""
    return load_problem_file(scenario_path(name))


def load_problem(path) -> Problem:
    """Execute a problem file and return its module-level ``problem``.

    ``path`` may also name a shipped scenario (``tdmp.load_problem("irregular")``), as every
    command takes it (:data:`tdmp.scenarios.SCENARIOS`). :func:`load_problem_file` gives the
    file's other names as well.

    Raises
    ------
    TdmpError
        If the file is missing, raises, or defines no :class:`Problem` named ``problem``.
    """
    return load_problem_file(path)["problem"]


def _missing_data_hint(path: Path) -> str:
    """How to make a problem file's missing demonstrations: by running the file, where it
    writes them when run as a script (the shipped problems' convention), else by hand."""
    try:
        runs_as_script = "__main__" in path.read_text(errors="replace")
    except OSError:
        runs_as_script = False
    if runs_as_script:
        return f"; run `python {path}` first, which writes its demonstrations"
    return ("; record or plan the demonstrations first (tdmp.plan_demonstrations, then "
            "Demonstrations.save)")


def load_problem_file(path) -> dict:
    """Execute a problem file once and return its module namespace.

    Its ``problem`` is checked to be a :class:`Problem`; the other names that
    ``docs/contract.md`` describes (``TEST_QUERIES``, ``make_demonstrations``) are the
    file's own.

    Raises
    ------
    TdmpError
        As :func:`load_problem`.
    """
    path = as_path(problem_path(path) if isinstance(path, str) else path, "problem file")
    check_input_file(path, "a problem file (.py)", missing="no such problem file")
    if path.suffix.lower() in (".npz", ".npy", ".csv", ".json", ".bag", ".db3", ".mcap"):
        hint = (" (a model file: give the problem first, then the model, as in tdmp "
                "generate PROBLEM.py MODEL.npz)" if path.suffix.lower() == ".npz" else "")
        raise TdmpError(f"{path}: not a problem file: a problem is a Python file (.py) that "
                        f"defines `problem = tdmp.Problem(...)`{hint}")
    if path.is_file() and zipfile.is_zipfile(path):   # runpy would look for __main__ in it
        raise TdmpError(f"{path}: not a problem file but a zip archive (a model or "
                        f"demonstrations .npz?); a problem is a Python file (.py) that "
                        f"defines `problem = tdmp.Problem(...)`")
    numpy_errors = np.geterr()   # a problem file that changes them must not change tdmp's
    try:
        with warnings.catch_warnings():   # nor its warning filters
            namespace = runpy.run_path(str(path), run_name="tdmp_problem")
    except TdmpError as exc:
        missing = str(exc).endswith(".npz: no such file")
        raise TdmpError(f"{path}: {exc}{_missing_data_hint(path) if missing else ''}") from None
    except (KeyboardInterrupt, MemoryError):
        raise
    except SystemExit as exc:
        raise TdmpError(f"{path}: the problem file called sys.exit({exc.code!r}) instead of "
                        f"defining `problem`") from None
    except BaseException as exc:  # a user's file can raise anything; report it on one line
        missing = (isinstance(exc, FileNotFoundError)
                   and str(getattr(exc, "filename", "") or "").endswith(".npz"))
        raise TdmpError(f"{path}: the problem file raised {exception_line(exc)}"
                        f"{_missing_data_hint(path) if missing else ''}") from None
    finally:
        np.seterr(**numpy_errors)
    if "problem" not in namespace:
        raise TdmpError(f"{path}: defines no module-level `problem` (expected "
                        f"problem = tdmp.Problem(...))")
    if not isinstance(namespace["problem"], Problem):
        raise TdmpError(f"{path}: `problem` is a {type(namespace['problem']).__name__}, "
                        f"expected tdmp.Problem")
    return namespace
