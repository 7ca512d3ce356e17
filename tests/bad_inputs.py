"""A catalogue of bad inputs to the command line, shared by the test and the docs table.

Each case is ``(name, build)``: ``build(tmp)`` writes whatever files the case needs into the
directory ``tmp`` and returns the command-line arguments; the output files a case could write
are ``tmp/out*``. ``scripts/bad_inputs_table.py`` runs them all and writes
``docs/bad_inputs.md``; ``tests/test_bad_inputs.py`` checks every one gets a single line on
stderr, no traceback, a non-zero exit and no output file.
"""

from __future__ import annotations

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


def case_problem_missing(tmp):
    return _fit(tmp / "nowhere.py", tmp)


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


def case_unknown_method(tmp):
    return _fit(_setup(tmp), tmp, method="sgd")


def case_demos_missing(tmp):
    return _fit(_problem(tmp, demos="missing.npz"), tmp)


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


def case_query_dim_vs_bounds(tmp):
    return _fit(_setup(tmp, bounds="[(0.5, 2.0), (0.0, 1.0)]"), tmp)


def case_start_dim_vs_demos(tmp):
    return _fit(_setup(tmp, start="np.zeros(3)"), tmp)


def case_negative_clearance(tmp):
    return _fit(_setup(tmp, clearance="-0.1"), tmp)


def case_bounds_reversed(tmp):
    return _fit(_setup(tmp, bounds="[(2.0, 0.5)]"), tmp)


def case_bad_dmp_setting(tmp):
    return _fit(_setup(tmp, n_basis="0"), tmp)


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


def case_queries_text(tmp):
    return _generate(tmp, _model(tmp), "1.0\nabc\n")


def case_queries_columns(tmp):
    return _generate(tmp, _model(tmp), "1.0\n1.0,2.0\n")


def case_queries_nan(tmp):
    return _generate(tmp, _model(tmp), "1.0\nnan\n")


def case_queries_empty(tmp):
    return _generate(tmp, _model(tmp), "# only a comment\n\n")


def case_queries_binary(tmp):
    model = _model(tmp)
    (tmp / "queries.csv").write_bytes(b"\xff\xfe\x00\x01\x02")
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "queries.csv"), "--out", str(tmp / "out.npz")]


def case_queries_out_of_bounds_strict(tmp):
    return _generate(tmp, _model(tmp), "1.0\n5.0\n", "--strict")


def case_refine_start_in_obstacle(tmp):
    _good_demos(tmp)
    problem = _problem(tmp, radius="0.8", start="np.array([0.0, 3.6])")
    queries = np.array([[0.5], [1.0], [1.5], [2.0]])
    paths = _paths(queries[:, 0]) + np.array([0.0, 3.6]) * (1 - TIMES[:, None])
    _good_demos(tmp, trajectories=paths)
    return ["refine", str(problem), "--method", "qp", "--out", str(tmp / "out.npz")]


def case_refine_unknown_method(tmp):
    return ["refine", str(_setup(tmp)), "--method", "cma", "--out", str(tmp / "out.npz")]


def case_missing_required_option(tmp):
    return ["fit", str(_setup(tmp)), "--method", "kr"]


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


def case_experiment_unknown(tmp):
    return ["experiment", "fig99", "--out", str(tmp / "out")]


CASES = {name[len("case_"):].replace("_", " "): function
         for name, function in sorted(globals().items()) if name.startswith("case_")}
