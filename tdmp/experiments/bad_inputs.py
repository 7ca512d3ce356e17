"""The catalogue of bad inputs to the command line: the table of ``docs/bad_inputs.md``.

Each case is ``(name, build)``: ``build(tmp)`` writes whatever files the case needs into the
directory ``tmp`` and returns the command-line arguments; the output files a case could write
are ``tmp/out*``. ``tdmp experiment bad-inputs --docs docs`` runs them all (:func:`run`) and
writes the table; ``tests/test_bad_inputs.py`` checks that every one gets a single line on
stderr, no traceback, a non-zero exit and no output file, and that the table says what the
command line says today.

Usage::

    tdmp experiment bad-inputs [--out DIR] [--docs docs]
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

TIMES = np.linspace(0.0, 1.0, 60)
PROBLEM_TEMPLATE = """
import numpy as np
import tdmp
from pathlib import Path

task = tdmp.Task(start={start}, goal=lambda q: np.array([q[0], 8.0]),
                 obstacles=[tdmp.Circle(center=(0.0, 4.0), radius={radius})],
                 query_bounds={bounds}, clearance={clearance})
problem = tdmp.Problem(dmp=tdmp.DMP(n_basis={n_basis}), task=task,
                       demos=tdmp.Demonstrations.load(Path(__file__).with_name("{demos}")))
"""


def _paths(queries, side=1.0):
    s = TIMES**3 * (10 - 15 * TIMES + 6 * TIMES**2)
    bump = np.sin(np.pi * s) ** 2
    return np.stack([np.stack([q * s + side * 1.5 * bump, 8.0 * s], axis=1) for q in queries])


def _good_demos(tmp: Path, name="demos.npz", **override) -> Path:
    queries = np.array([[0.5], [1.0], [1.5], [2.0]])
    arrays = {"queries": queries, "trajectories": _paths(queries[:, 0]), "times": TIMES}
    arrays.update(override)
    np.savez(tmp / name, **arrays)
    return tmp / name


def _problem(tmp: Path, name="problem.py", demos="demos.npz", start="np.zeros(2)",
             radius="0.8", bounds="[(0.5, 2.0)]", clearance="0.05", n_basis="8") -> Path:
    (tmp / name).write_text(PROBLEM_TEMPLATE.format(start=start, radius=radius, bounds=bounds,
                                                    clearance=clearance, n_basis=n_basis,
                                                    demos=demos))
    return tmp / name


def _setup(tmp: Path, **problem) -> Path:
    _good_demos(tmp)
    return _problem(tmp, **problem)


def _fit(problem: Path, tmp: Path, method="lwr"):
    return ["fit", str(problem), "--method", method, "--out", str(tmp / "out.npz")]


def _model(tmp: Path) -> Path:
    from tdmp.cli import main

    problem = _setup(tmp)
    assert main(["fit", str(problem), "--method", "kr", "--out", str(tmp / "model.npz")]) == 0
    return tmp / "model.npz"


def _generate(tmp: Path, model: Path, queries: str, *extra):
    (tmp / "queries.csv").write_text(queries)
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "queries.csv"), "--out", str(tmp / "out.npz"), *extra]


def case_problem_syntax_error(tmp):
    (tmp / "problem.py").write_text("import tdmp\nproblem = (\n")
    return _fit(tmp / "problem.py", tmp)


def case_problem_raises(tmp):
    (tmp / "problem.py").write_text("raise RuntimeError('my data is not there')\n")
    return _fit(tmp / "problem.py", tmp)


def case_problem_undefined(tmp):
    (tmp / "problem.py").write_text("x = 1\n")
    return _fit(tmp / "problem.py", tmp)


def case_problem_wrong_type(tmp):
    (tmp / "problem.py").write_text("problem = 42\n")
    return _fit(tmp / "problem.py", tmp)


def case_demos_not_npz(tmp):
    (tmp / "demos.npz").write_bytes(b"\x00\x01 this is not a zip file")
    return _fit(_problem(tmp), tmp)


def case_demos_text_file(tmp):
    (tmp / "demos.npz").write_text("queries,trajectories,times\n1,2,3\n")
    return _fit(_problem(tmp), tmp)


def case_demos_missing_key(tmp):
    queries = np.array([[0.5], [1.0]])
    np.savez(tmp / "demos.npz", queries=queries, trajectories=_paths(queries[:, 0]))
    return _fit(_problem(tmp), tmp)


def case_demos_nan(tmp):
    paths = _paths([0.5, 1.0, 1.5, 2.0])
    paths[1, 10, 0] = np.nan
    _good_demos(tmp, trajectories=paths)
    return _fit(_problem(tmp), tmp)


def case_demos_inf_query(tmp):
    _good_demos(tmp, queries=np.array([[0.5], [np.inf], [1.5], [2.0]]))
    return _fit(_problem(tmp), tmp)


def case_times_not_increasing(tmp):
    times = TIMES.copy()
    times[30] = times[29]
    _good_demos(tmp, times=times)
    return _fit(_problem(tmp), tmp)


def case_times_length_mismatch(tmp):
    _good_demos(tmp, times=TIMES[:-5])
    return _fit(_problem(tmp), tmp)


def case_queries_count_mismatch(tmp):
    _good_demos(tmp, queries=np.array([[0.5], [1.0], [1.5]]))
    return _fit(_problem(tmp), tmp)


def case_trajectories_wrong_ndim(tmp):
    _good_demos(tmp, trajectories=_paths([0.5, 1.0, 1.5, 2.0])[:, :, 0])
    return _fit(_problem(tmp), tmp)


def case_single_demo_for_lwr(tmp):
    queries = np.array([[1.0]])
    _good_demos(tmp, queries=queries, trajectories=_paths([1.0]))
    return _fit(_problem(tmp), tmp)


def case_out_directory_missing(tmp):
    return ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "out" / "x.npz")]


def case_out_is_directory(tmp):
    (tmp / "out").mkdir()
    return ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "out")]


def case_model_missing(tmp):
    _setup(tmp)
    return _generate(tmp, tmp / "nomodel.npz", "1.0\n")


def case_model_corrupt(tmp):
    _setup(tmp)
    (tmp / "model.npz").write_bytes(b"PK\x03\x04 truncated")
    return _generate(tmp, tmp / "model.npz", "1.0\n")


def case_model_not_tdmp(tmp):
    _setup(tmp)
    np.savez(tmp / "model.npz", x=np.zeros(3))
    return _generate(tmp, tmp / "model.npz", "1.0\n")


def case_model_wrong_version(tmp):
    model = _model(tmp)
    with np.load(model) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays["meta"]))
    meta["version"] = 99
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp / "model.npz", **arrays)
    return _generate(tmp, model, "1.0\n")


def case_model_other_problem(tmp):
    model = _model(tmp)
    _problem(tmp, n_basis="12")               # same file name, other DMP settings
    return _generate(tmp, model, "1.0\n")


def case_queries_missing(tmp):
    model = _model(tmp)
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "none.csv"), "--out", str(tmp / "out.npz")]


def case_queries_binary(tmp):
    model = _model(tmp)
    (tmp / "queries.csv").write_bytes(b"\xff\xfe\x00\x01\x02")
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "queries.csv"), "--out", str(tmp / "out.npz")]


def case_refine_start_in_obstacle(tmp):
    _good_demos(tmp)
    problem = _problem(tmp, radius="0.8", start="np.array([0.0, 3.6])")
    queries = np.array([[0.5], [1.0], [1.5], [2.0]])
    paths = _paths(queries[:, 0]) + np.array([0.0, 3.6]) * (1 - TIMES[:, None])
    _good_demos(tmp, trajectories=paths)
    return ["refine", str(problem), "--method", "qp", "--out", str(tmp / "out.npz")]


def case_sweep_bad_toml(tmp):
    (tmp / "sweep.toml").write_text("[sweep\nproblems = \n")
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out")]


def case_sweep_unknown_setting(tmp):
    (tmp / "sweep.toml").write_text("[sweep]\nproblems = ['boundary']\nmethods = ['lwr']\n"
                                    "[params.lwr]\nkernel_count = [2]\n")
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out")]


def case_sweep_bad_workers(tmp):
    (tmp / "sweep.toml").write_text("[sweep]\nproblems = ['boundary']\nmethods = ['kr']\n")
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out"), "--workers", "0"]



# ---------------------------------------------------------------- round two (issue 14)
CUSTOM_TEMPLATE = """
import numpy as np
import tdmp
from pathlib import Path

demos = tdmp.Demonstrations.load(Path(__file__).with_name("demos.npz"))
{before}
task = tdmp.Task(start={start}, goal={goal}, obstacles={obstacles},
                 query_bounds={bounds}, clearance={clearance}{task_extra})
problem = tdmp.Problem(dmp={dmp}, task=task, demos=demos)
{after}
"""


def _custom(tmp: Path, *, before="", after="", start="np.zeros(2)",
            goal="lambda q: np.array([q[0], 8.0])",
            obstacles="[tdmp.Circle(center=(0.0, 4.0), radius=0.8)]", bounds="[(0.5, 2.0)]",
            clearance="0.05", task_extra="", dmp="tdmp.DMP(n_basis=8)", demos=True) -> Path:
    if demos and not (tmp / "demos.npz").exists():
        _good_demos(tmp)
    (tmp / "problem.py").write_text(CUSTOM_TEMPLATE.format(
        before=before, after=after, start=start, goal=goal, obstacles=obstacles, bounds=bounds,
        clearance=clearance, task_extra=task_extra, dmp=dmp))
    return tmp / "problem.py"


def _generate_with(tmp: Path, queries="1.25\n", **problem) -> list[str]:
    """A KR model of the good problem, then the problem file replaced by a variant (same DMP
    and times) whose functions fail at queries that are not a demonstration's."""
    model = _model(tmp)
    _custom(tmp, **problem)
    return _generate(tmp, model, queries)


def _write_problem(tmp: Path, text: str) -> list[str]:
    (tmp / "problem.py").write_text(text)
    return _fit(tmp / "problem.py", tmp, method="kr")


def _sweep(tmp: Path, text: str, *extra) -> list[str]:
    (tmp / "sweep.toml").write_text(text)
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out"), "--quiet", *extra]


GOOD_SWEEP = "[sweep]\nproblems = ['boundary']\nmethods = ['kr']\n"


def _model_with(tmp: Path, change) -> list[str]:
    """A KR model whose file is rewritten by ``change(arrays, meta)``."""
    model = _model(tmp)
    with np.load(model) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays["meta"]))
    text = change(arrays, meta)
    arrays["meta"] = np.array(text if isinstance(text, str) else json.dumps(meta))
    np.savez(model, **arrays)
    return _generate(tmp, model, "1.0\n")


# Outputs that would replace an input.
def case_out_is_the_queries_file(tmp):
    argv = _generate(tmp, _model(tmp), "1.0\n")
    return argv[:-1] + [str(tmp / "queries.csv")]


def case_out_is_the_model_file(tmp):
    argv = _generate(tmp, _model(tmp), "1.0\n")
    return argv[:-1] + [str(tmp / "model.npz")]


def case_out_is_the_problem_through_a_symlink(tmp):
    problem = _setup(tmp)
    (tmp / "link.py").symlink_to(problem)
    return ["fit", str(problem), "--method", "kr", "--out", str(tmp / "link.py")]


def case_out_parent_is_a_file(tmp):
    problem = _setup(tmp)
    return ["fit", str(problem), "--method", "kr", "--out", str(problem / "model.npz")]


# The problem's own functions failing after the file loaded.
def case_goal_raises_at_a_new_query(tmp):
    return _generate_with(tmp, goal="lambda q: np.array([q[0], 8.0]) if q[0] in (0.5, 1.0, "
                                    "1.5, 2.0) else 1 / 0")


def case_goal_wrong_length_at_a_new_query(tmp):
    return _generate_with(tmp, goal="lambda q: np.array([q[0], 8.0] + [0.0] * (q[0] not in "
                                    "(0.5, 1.0, 1.5, 2.0)))")


def case_goal_returns_text_at_a_new_query(tmp):
    return _generate_with(tmp, goal="lambda q: np.array([q[0], 8.0]) if q[0] in (0.5, 1.0, "
                                    "1.5, 2.0) else 'north'")


def case_goal_returns_nan_at_a_new_query(tmp):
    return _generate_with(tmp, goal="lambda q: np.array([q[0], 8.0 if q[0] in (0.5, 1.0, 1.5, "
                                    "2.0) else np.nan])")


def case_start_raises_at_a_new_query(tmp):
    return _generate_with(tmp, start="lambda q: np.zeros(2) if q[0] in (0.5, 1.0, 1.5, 2.0) "
                                     "else {}['missing']")


def case_obstacles_raise_at_a_new_query(tmp):
    return _generate_with(tmp, obstacles="lambda q: [tdmp.Circle((0.0, 4.0), 0.8)] if q[0] in "
                                         "(0.5, 1.0, 1.5, 2.0) else [][1]")


def case_obstacles_not_obstacles_at_a_new_query(tmp):
    return _generate_with(tmp, obstacles="lambda q: [tdmp.Circle((0.0, 4.0), 0.8)] if q[0] in "
                                         "(0.5, 1.0, 1.5, 2.0) else ['rock']")


def case_obstacles_exception_without_message(tmp):
    return _generate_with(tmp, before="class Silent(Exception):\n    pass\n"
                          "def rocks(q):\n    if q[0] not in (0.5, 1.0, 1.5, 2.0):\n"
                          "        raise Silent()\n    return [tdmp.Circle((0.0, 4.0), 0.8)]",
                          obstacles="rocks")


def case_via_points_function_raises(tmp):
    _custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=lambda q: 1 / 0)")
    return ["refine", str(tmp / "problem.py"), "--method", "qp", "--out", str(tmp / "out.npz")]


def case_via_points_function_returns_junk(tmp):
    _custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=lambda q: [(0.5,)])")
    return ["refine", str(tmp / "problem.py"), "--method", "qp", "--out", str(tmp / "out.npz")]


def case_task_goal_function_raises(tmp):
    _custom(tmp, task_extra=", cost=tdmp.TaskCost(task_goal=lambda q: q[5])")
    return ["refine", str(tmp / "problem.py"), "--method", "pibb", "--out",
            str(tmp / "out.npz")]


# Problem files that leave through the back door.
def case_problem_file_is_a_directory(tmp):
    (tmp / "problem.py").mkdir()
    return _fit(tmp / "problem.py", tmp, method="kr")


def case_problem_file_binary(tmp):
    (tmp / "problem.py").write_bytes(b"\x00\xff\xfe garbage \x00")
    return _fit(tmp / "problem.py", tmp, method="kr")


def case_problem_file_not_utf8(tmp):
    (tmp / "problem.py").write_bytes(b"x = '\xe9'\n")
    return _fit(tmp / "problem.py", tmp, method="kr")


# Sizes that would exhaust memory.
def case_memory_budget_not_a_number(tmp, monkeypatch=None):
    import os

    os.environ["TDMP_MAX_MEMORY_GB"] = "lots"   # removed again by the test's cleanup
    return _fit(_setup(tmp), tmp, method="kr")


# Degenerate settings.
def case_dmp_tau_nan(tmp):
    return _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=float('nan'))"), tmp, method="kr")


def case_dmp_goal_scaling_not_bool(tmp):
    return _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, goal_scaling='yes')"), tmp, method="kr")


def case_demos_zero_dimensions(tmp):
    _good_demos(tmp, trajectories=np.zeros((4, TIMES.size, 0)))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_zero_query_dimensions(tmp):
    _good_demos(tmp, queries=np.zeros((4, 0)))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_complex(tmp):
    _good_demos(tmp, trajectories=_paths([0.5, 1.0, 1.5, 2.0]) * (1 + 1e-3j))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_strings(tmp):
    _good_demos(tmp, queries=np.array([["a"], ["b"], ["c"], ["d"]]))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_object_array(tmp):
    _good_demos(tmp, queries=np.array([[0.5], [1.0], [None], [2.0]], dtype=object))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_empty_file(tmp):
    (tmp / "demos.npz").write_bytes(b"")
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_no_demonstrations(tmp):
    _good_demos(tmp, queries=np.zeros((0, 1)), trajectories=np.zeros((0, TIMES.size, 2)))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_one_sample_time(tmp):
    _good_demos(tmp, trajectories=_paths([0.5, 1.0, 1.5, 2.0])[:, :1], times=TIMES[:1])
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_queries_3d(tmp):
    _good_demos(tmp, queries=np.zeros((4, 1, 1)))
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_is_a_directory(tmp):
    (tmp / "demos.npz").mkdir()
    return _fit(_problem(tmp), tmp, method="kr")


def case_circle_negative_radius(tmp):
    return _fit(_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), -1.0)]"), tmp, method="kr")


def case_task_cost_malformed_via_points(tmp):
    return _fit(_custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=[(0.5, 'x')])"), tmp,
                method="kr")


# Model files valid as zips but wrong inside.
def case_model_targets_disagree_with_meta(tmp):
    def change(arrays, meta):
        arrays["fitted_targets"] = arrays["fitted_targets"][:, :5]
    return _model_with(tmp, change)


def case_model_fitted_info_wrong_type(tmp):
    def change(arrays, meta):
        meta["fitted"] = [1, 2]
    return _model_with(tmp, change)


def case_model_bandwidth_zero(tmp):
    def change(arrays, meta):
        arrays["fitted_bandwidth"] = np.zeros_like(arrays["fitted_bandwidth"])
    return _model_with(tmp, change)


def case_model_bandwidth_negative(tmp):
    def change(arrays, meta):
        arrays["fitted_bandwidth"] = -arrays["fitted_bandwidth"]
    return _model_with(tmp, change)


def case_model_array_nan(tmp):
    def change(arrays, meta):
        arrays["fitted_targets"] = arrays["fitted_targets"] * np.nan
    return _model_with(tmp, change)


def case_model_params_unknown(tmp):
    def change(arrays, meta):
        meta["params"]["kernel"] = "gauss"
    return _model_with(tmp, change)


def case_model_params_wrong_type(tmp):
    def change(arrays, meta):
        meta["params"]["bandwidth_factor"] = "wide"
    return _model_with(tmp, change)


def case_model_dmp_params_invalid(tmp):
    def change(arrays, meta):
        meta["dmp"]["n_basis"] = -3
    return _model_with(tmp, change)


def case_model_dims_zero(tmp):
    def change(arrays, meta):
        meta["dim"] = 0
    return _model_with(tmp, change)


def case_model_times_missing(tmp):
    def change(arrays, meta):
        del arrays["times"]
    return _model_with(tmp, change)


def case_model_queries_disagree_with_targets(tmp):
    def change(arrays, meta):
        arrays["fitted_queries"] = arrays["fitted_queries"][:2]
    return _model_with(tmp, change)


def case_model_is_a_directory(tmp):
    _setup(tmp)
    (tmp / "model.npz").mkdir()
    return _generate(tmp, tmp / "model.npz", "1.0\n")


def case_model_other_sample_times(tmp):
    model = _model(tmp)
    times = np.linspace(0.0, 1.0, 70)
    queries = np.array([[0.5], [1.0], [1.5], [2.0]])
    s = times**3 * (10 - 15 * times + 6 * times**2)
    paths = np.stack([np.stack([q * s, 8.0 * s], axis=1) for q in queries[:, 0]])
    np.savez(tmp / "demos.npz", queries=queries, trajectories=paths, times=times)
    return _generate(tmp, model, "1.0\n")


# Sweeps.
def case_sweep_file_is_a_directory(tmp):
    (tmp / "sweep.toml").mkdir()
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out")]


def case_sweep_results_is_a_directory(tmp):
    (tmp / "results").mkdir()
    (tmp / "results" / "results.jsonl").mkdir()
    (tmp / "sweep.toml").write_text(GOOD_SWEEP)
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "results"), "--quiet"]


def case_sweep_results_line_without_key(tmp):
    (tmp / "results").mkdir()
    (tmp / "results" / "results.jsonl").write_text('{"status": "ok"}\n')
    (tmp / "sweep.toml").write_text(GOOD_SWEEP)
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "results"), "--quiet"]


def case_sweep_not_utf8(tmp):
    (tmp / "sweep.toml").write_bytes(b"[sweep]\nproblems = ['\xe9']\n")
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out")]


def case_sweep_out_is_a_file(tmp):
    (tmp / "sweep.toml").write_text(GOOD_SWEEP)
    (tmp / "blocker").write_text("x")
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "blocker" / "sub")]


# Queries and other command-line inputs.
def case_queries_file_is_a_directory(tmp):
    model = _model(tmp)
    (tmp / "queries.csv").mkdir()
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "queries.csv"), "--out", str(tmp / "out.npz")]


def case_experiment_out_is_a_file(tmp):
    (tmp / "blocker").write_text("x")
    return ["experiment", "boundary", "--out", str(tmp / "blocker" / "dir")]


def case_experiment_docs_for_experiment_without_page(tmp):
    (tmp / "docs").mkdir()
    return ["experiment", "boundary", "--out", str(tmp / "out"), "--docs", str(tmp / "docs")]


def case_refine_pibb_cma_start_in_obstacle(tmp):
    argv = case_refine_start_in_obstacle(tmp)
    argv[argv.index("qp")] = "pibb-cma"
    return argv



# ---------------------------------------------------------------- found by a hostile tester
def case_movements_one_dimensional_with_planar_obstacles(tmp):
    _good_demos(tmp, trajectories=_paths([0.5, 1.0, 1.5, 2.0])[:, :, :1])
    return _fit(_custom(tmp, start="np.zeros(1)", goal="lambda q: np.array([q[0]])"), tmp,
                method="kr")


def case_movements_three_dimensional_without_an_arm(tmp):
    paths = np.concatenate([_paths([0.5, 1.0, 1.5, 2.0]), np.zeros((4, TIMES.size, 1))], 2)
    _good_demos(tmp, trajectories=paths)
    return ["refine", str(_custom(tmp, start="np.zeros(3)",
                                  goal="lambda q: np.array([q[0], 8.0, 0.0])")),
            "--method", "qp", "--out", str(tmp / "out.npz")]


def case_task_goal_three_dimensional(tmp):
    _custom(tmp, task_extra=", cost=tdmp.TaskCost(task_goal=lambda q: np.zeros(3))")
    return ["refine", str(tmp / "problem.py"), "--method", "qp", "--out", str(tmp / "out.npz")]


def case_via_point_three_dimensional(tmp):
    return _fit(_custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=[(0.5, (1, 1, 1))])"),
                tmp, method="kr")


def case_dmp_huge_stiffness(tmp):
    return _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, stiffness=1e300)"), tmp, method="kr")


def case_demos_too_large_to_square(tmp):
    _good_demos(tmp, trajectories=_paths([0.5, 1.0, 1.5, 2.0]) * 1e300)
    return _fit(_problem(tmp), tmp, method="lwr")


def case_circle_radius_huge(tmp):
    return _fit(_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), 1e300)]"), tmp, method="kr")


def case_times_far_too_short(tmp):
    _good_demos(tmp, times=TIMES * 1e-300)
    return _fit(_problem(tmp), tmp, method="kr")


def case_times_as_time_spans(tmp):
    _good_demos(tmp, times=(TIMES * 1000).astype("timedelta64[ms]"))
    return _fit(_problem(tmp), tmp, method="kr")


def case_out_name_not_utf8(tmp):
    import os

    return ["fit", str(_setup(tmp)), "--method", "kr", "--out",
            os.fsdecode(bytes(tmp / "out") + b"\xff" * 300 + b".npz")]


def case_out_is_a_fifo(tmp):
    import os

    os.mkfifo(tmp / "pipe")
    return ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "pipe")]


def case_model_is_a_fifo(tmp):
    import os

    _setup(tmp)
    os.mkfifo(tmp / "model.npz")
    return _generate(tmp, tmp / "model.npz", "1.0\n")


def case_model_method_a_list(tmp):
    def change(arrays, meta):
        meta["method"] = ["kr"]
    return _model_with(tmp, change)


def case_model_query_dim_absurd(tmp):
    def change(arrays, meta):
        meta["query_dim"] = 10**10
    return _model_with(tmp, change)


def case_demos_header_claims_terabytes(tmp):
    import zipfile

    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (10**12,)})
    _good_demos(tmp, name="good.npz")
    with zipfile.ZipFile(tmp / "demos.npz", "w") as archive:
        with np.load(tmp / "good.npz") as good:
            for key in ("trajectories", "times"):
                with archive.open(f"{key}.npy", "w") as member:
                    np.lib.format.write_array(member, good[key])
        archive.writestr("queries.npy", buffer.getvalue() + b"\x00" * 64)
    return _fit(_problem(tmp), tmp, method="kr")


def case_memory_budget_nan(tmp):
    import os

    os.environ["TDMP_MAX_MEMORY_GB"] = "nan"   # restored by the test
    return _fit(_setup(tmp), tmp, method="kr")


def case_sweep_results_with_a_broken_line_in_the_middle(tmp):
    (tmp / "results").mkdir()
    (tmp / "results" / "results.jsonl").write_text('{"key": "aaaa"}\n\x00\x00\n'
                                                   '{"key": "bbbb"}\n')
    (tmp / "sweep.toml").write_text(GOOD_SWEEP)
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "results"), "--quiet"]


def case_experiment_results_name_taken_by_a_directory(tmp):
    (tmp / "expdir" / "metrics.json").mkdir(parents=True)
    return ["experiment", "boundary", "--out", str(tmp / "expdir")]


# ---------------------------------------------------------------- a second hostile round
def case_docs_page_not_utf8(tmp):
    from tdmp.experiments import markers

    (tmp / "docs").mkdir()
    begin, end = markers("regression")
    (tmp / "docs" / "regression.md").write_bytes(f"{begin}\n{end}\n".encode() + b"\xe9\xff")
    return ["experiment", "regression", "--out", str(tmp / "out"), "--docs", str(tmp / "docs")]


def case_docs_img_is_a_file(tmp):
    from tdmp.experiments import markers

    (tmp / "docs").mkdir()
    begin, end = markers("regression")
    (tmp / "docs" / "regression.md").write_text(f"{begin}\n{end}\n")
    (tmp / "docs" / "img").write_text("not a directory")
    return ["experiment", "regression", "--out", str(tmp / "out"), "--docs", str(tmp / "docs")]


#: The cases that are one call of the helpers above: name -> build(tmp).
ONE_CALL_CASES = {
    "bad dmp setting":
        lambda tmp: _fit(_setup(tmp, n_basis='0'), tmp),
    "bounds empty":
        lambda tmp: _fit(_custom(tmp, bounds='[]'), tmp, method='kr'),
    "bounds huge":
        lambda tmp: _fit(_custom(tmp, bounds='[(-1e308, 1e308)]'), tmp, method='task'),
    "bounds nan":
        lambda tmp: _fit(_custom(tmp, bounds="[(0.5, float('nan'))]"), tmp, method='kr'),
    "bounds reversed":
        lambda tmp: _fit(_setup(tmp, bounds='[(2.0, 0.5)]'), tmp),
    "bounds three columns":
        lambda tmp: _fit(_custom(tmp, bounds="[(0.5, 1.0, 2.0)]"), tmp, method="kr"),
    "circle radius beyond osqp infinity":
        lambda tmp: ["refine", str(_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), 1e40)]")),
                     "--method", "qp", "--out", str(tmp / "out.npz")],
    "clearance huge":
        lambda tmp: ["refine", str(_custom(tmp, clearance="1e300")), "--method", "qp", "--out",
                     str(tmp / "out.npz")],
    "clearance nan":
        lambda tmp: _fit(_custom(tmp, clearance="float('nan')"), tmp, method='kr'),
    "demos missing":
        lambda tmp: _fit(_problem(tmp, demos='missing.npz'), tmp),
    "dmp huge n basis":
        lambda tmp: _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=200000)"), tmp, method="kr"),
    "dmp huge substeps":
        lambda tmp: _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, substeps=10**9)"), tmp, method="kr"),
    "dmp huge tau":
        lambda tmp: _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=1e300)"), tmp, method="kr"),
    "dmp tiny tau":
        lambda tmp: _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=1e-12)"), tmp, method="kr"),
    "dmp unknown setting":
        lambda tmp: _fit(_custom(tmp, dmp="tdmp.DMP(n_basis=8, basis=8)"), tmp, method="kr"),
    "ellipse zero radius":
        lambda tmp: _fit(_custom(tmp, obstacles="[tdmp.Ellipse((0.0, 4.0), (1.0, 0.0))]"), tmp,
                         method="kr"),
    "experiment docs missing":
        lambda tmp: ["experiment", "refinement", "--out", str(tmp / "out"), "--docs",
                     str(tmp / "nodocs")],
    "experiment list with a name":
        lambda tmp: ['experiment', '--list', 'boundary'],
    "experiment unknown":
        lambda tmp: ['experiment', 'fig99', '--out', str(tmp / 'out')],
    "experiment without name":
        lambda tmp: ['experiment', '--out', str(tmp / 'out')],
    "goal calls sys exit":
        lambda tmp: _generate_with(tmp, before="import sys", goal="lambda q: np.array([q[0], 8.0]) "
                                   "if q[0] in (0.5, 1.0, 1.5, 2.0) else sys.exit(3)"),
    "goal inside an obstacle":
        lambda tmp: _fit(_custom(tmp, obstacles="[tdmp.Ellipse((1.0, 8.0), (6.0, 1.0))]"), tmp,
                         method="task"),
    "missing required option":
        lambda tmp: ['fit', str(_setup(tmp)), '--method', 'kr'],
    "model meta a list":
        lambda tmp: _model_with(tmp, lambda arrays, meta: '[1, 2, 3]'),
    "model meta nested deep":
        lambda tmp: _model_with(tmp, lambda arrays, meta: "[" * 200000 + "]" * 200000),
    "model meta not json":
        lambda tmp: _model_with(tmp, lambda arrays, meta: '{not json'),
    "negative clearance":
        lambda tmp: _fit(_setup(tmp, clearance='-0.1'), tmp),
    "negative seed":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--seed", "-1", "--out",
                     str(tmp / "out.npz")],
    "obstacle of the base class":
        lambda tmp: _fit(_custom(tmp, obstacles="[tdmp.Obstacle()]"), tmp, method="kr"),
    "obstacle subclass of the user":
        lambda tmp: _fit(_custom(tmp, before="class Rock(tdmp.Obstacle):\n    pass",
                                 obstacles="[Rock()]"), tmp, method="kr"),
    "obstacles a string":
        lambda tmp: _fit(_custom(tmp, obstacles="'rocks'"), tmp, method='kr'),
    "obstacles exception whose str raises":
        lambda tmp: _generate_with(tmp, before="class Odd(Exception):\n    def __str__(self):\n"
                                   "        raise RuntimeError('no')\n"
                                   "def rocks(q):\n    if q[0] not in (0.5, 1.0, 1.5, 2.0):\n"
                                   "        raise Odd()\n    return [tdmp.Circle((0.0, 4.0), 0.8)]",
                                   obstacles="rocks"),
    "out empty string":
        lambda tmp: ['fit', str(_setup(tmp)), '--method', 'kr', '--out', ''],
    "out ends with a slash":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "outdir") + "/"],
    "out is the demonstrations file":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "demos.npz")],
    "out is the problem file":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "problem.py")],
    "out name too long":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / ("o" * 300))],
    "out under proc":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", "/proc/tdmp-out.npz"],
    "problem calls sys exit 0":
        lambda tmp: _write_problem(tmp, 'import sys\nsys.exit(0)\n'),
    "problem exception str raises":
        lambda tmp: _write_problem(tmp, "class E(Exception):\n    def __str__(self):\n"
                                        "        raise ValueError('inner')\nraise E()\n"),
    "problem file empty":
        lambda tmp: _write_problem(tmp, ''),
    "problem imports missing module":
        lambda tmp: _write_problem(tmp, "import tdmp_no_such_module\n"),
    "problem is none":
        lambda tmp: _write_problem(tmp, 'problem = None\n'),
    "problem memory error":
        lambda tmp: _write_problem(tmp, "raise MemoryError('cannot allocate')\n"),
    "problem message starts with newline":
        lambda tmp: _write_problem(tmp, "raise ValueError('\\n\\nthe detail is here')\n"),
    "problem missing":
        lambda tmp: _fit(tmp / 'nowhere.py', tmp),
    "problem raises generatorexit":
        lambda tmp: _write_problem(tmp, 'raise GeneratorExit\n'),
    "problem raises systemexit with text":
        lambda tmp: _write_problem(tmp, "raise SystemExit('bye')\n"),
    "problem recursion":
        lambda tmp: _write_problem(tmp, 'def f():\n    return f()\nf()\n'),
    "queries columns":
        lambda tmp: _generate(tmp, _model(tmp), '1.0\n1.0,2.0\n'),
    "queries empty":
        lambda tmp: _generate(tmp, _model(tmp), '# only a comment\n\n'),
    "queries hex":
        lambda tmp: _generate(tmp, _model(tmp), '0x10\n'),
    "queries nan":
        lambda tmp: _generate(tmp, _model(tmp), '1.0\nnan\n'),
    "queries out of bounds strict":
        lambda tmp: _generate(tmp, _model(tmp), "1.0\n5.0\n", "--strict"),
    "queries overflow to infinity":
        lambda tmp: _generate(tmp, _model(tmp), '1.0\n1e400\n'),
    "queries text":
        lambda tmp: _generate(tmp, _model(tmp), '1.0\nabc\n'),
    "queries trailing comma":
        lambda tmp: _generate(tmp, _model(tmp), '1.0,\n'),
    "query dim vs bounds":
        lambda tmp: _fit(_setup(tmp, bounds='[(0.5, 2.0), (0.0, 1.0)]'), tmp),
    "refine negative seed":
        lambda tmp: ["refine", str(_setup(tmp)), "--method", "pibb", "--seed", "-7", "--out",
                     str(tmp / "out.npz")],
    "refine out is the demonstrations file":
        lambda tmp: ["refine", str(_setup(tmp)), "--method", "qp", "--out", str(tmp / "demos.npz")],
    "refine unknown method":
        lambda tmp: ["refine", str(_setup(tmp)), "--method", "cma", "--out", str(tmp / "out.npz")],
    "seed not an integer":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--seed", "1.5", "--out",
                     str(tmp / "out.npz")],
    "start dim vs demos":
        lambda tmp: _fit(_setup(tmp, start='np.zeros(3)'), tmp),
    "strict query just outside":
        lambda tmp: _generate(tmp, _model(tmp), "2.0000000000000004\n", "--strict"),
    "sweep empty parameter list":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + "[params.kr]\nbandwidth_factor = []\n"),
    "sweep grid bool":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + 'grid = true\n'),
    "sweep grid one":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + 'grid = 1\n'),
    "sweep grid too large":
        lambda tmp: _sweep(tmp, "[sweep]\nproblems = ['ellipse_outlier']\nmethods = ['kr']\n"
                                "grid = 100000\n"),
    "sweep malformed scheduler":
        lambda tmp: _sweep(tmp, GOOD_SWEEP, "--scheduler", "::not an address::"),
    "sweep negative seed":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + 'seeds = [-1]\n'),
    "sweep no seeds":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + 'seeds = []\n'),
    "sweep params method not a table":
        lambda tmp: _sweep(tmp, 'params = {kr = 3}\n' + GOOD_SWEEP),
    "sweep params not tables":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + 'params = 3\n'),
    "sweep problems empty":
        lambda tmp: _sweep(tmp, "[sweep]\nproblems = []\nmethods = ['kr']\n"),
    "sweep setting true for a number":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + "[params.kr]\nbandwidth_factor = true\n"),
    "sweep unknown method":
        lambda tmp: _sweep(tmp, "[sweep]\nproblems = ['boundary']\nmethods = ['gpr']\n"),
    "sweep unknown problem":
        lambda tmp: _sweep(tmp, "[sweep]\nproblems = ['no_such_scenario']\nmethods = ['kr']\n"),
    "sweep unknown table":
        lambda tmp: _sweep(tmp, GOOD_SWEEP + '[extra]\nx = 1\n'),
    "task cost negative weight":
        lambda tmp: _fit(_custom(tmp, task_extra=", cost=tdmp.TaskCost(acceleration=-1.0)"), tmp,
                         method="kr"),
    "task space not an arm":
        lambda tmp: _fit(_custom(tmp, task_extra=", task_space='arm'"), tmp, method="kr"),
    "task start none":
        lambda tmp: _fit(_custom(tmp, start='None'), tmp, method='kr'),
    "unknown method":
        lambda tmp: _fit(_setup(tmp), tmp, method='sgd'),
    "unknown option":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "out.npz"),
                     "--verbose"],
    "via point time nan":
        lambda tmp: _fit(_custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=[(float('nan'), "
                                                 "(1, 1))])"), tmp, method="kr"),
}

CASES = dict(sorted(
    [(name[len("case_"):].replace("_", " "), function)
     for name, function in globals().items() if name.startswith("case_")]
    + list(ONE_CALL_CASES.items())))


# ---------------------------------------------------------------- the table
def run_case(build) -> tuple[str, object, list[str], str]:
    """Run one case in a fresh temporary directory: (command, exit code, output files
    left, stderr with the directory shown as ``<tmp>``). The environment and the working
    directory are restored afterwards (some cases change them, as a problem file may)."""
    import contextlib
    import os
    import tempfile

    from ..cli import main

    environment, cwd = os.environ.copy(), os.getcwd()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            with contextlib.redirect_stdout(io.StringIO()):
                argv = build(Path(tmp))
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = main(argv)
                except SystemExit as exc:           # argparse exits directly
                    code = exc.code
            written = sorted(p.name for p in Path(tmp).glob("out*")
                             if p.is_file() or (p.is_dir() and any(p.iterdir())))
            return argv[0], code, written, err.getvalue().strip().replace(tmp, "<tmp>")
    finally:
        os.environ.clear()
        os.environ.update(environment)
        os.chdir(cwd)


def table_row(name: str, command: str, code, written, message: str) -> str:
    """The case's line in the table."""
    cell = message.replace("|", "\\|")
    return (f"| {name} | `tdmp {command}` | {code} | {'yes' if written else 'none'} | "
            f"{cell} |")


def run(out, scenarios=None) -> dict:
    """Run every case; write ``metrics.json`` (per case: command, exit code, message) and
    ``table.md``. A case that is not handled cleanly (exit 0, an output file left, or not
    one line) stops the run with its name."""
    from ..io import ensure_directory
    from ..reporting import write_results
    from ..validation import TdmpError

    out = ensure_directory(out)
    rows = ["| bad input | command | exit | output file | message |", "|---|---|---|---|---|"]
    results = {}
    for name, build in CASES.items():
        command, code, written, message = run_case(build)
        if code in (0, None) or written or len(message.splitlines()) != 1:
            raise TdmpError(f"bad input {name!r} is not handled cleanly (exit {code}, output "
                            f"{written}, message {message!r})")
        results[name] = {"command": command, "exit": code, "message": message}
        rows.append(table_row(name, command, code, written, message))
    table = "\n".join(rows) + "\n"
    write_results(out, results, table)
    print(f"{len(CASES)} bad inputs, each one line and no output file")
    return results
