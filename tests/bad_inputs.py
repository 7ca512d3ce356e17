"""The catalogue of bad inputs to the command line: the table of ``docs/bad_inputs.md``.

Each case is ``(name, build)``: ``build(tmp)`` writes whatever files the case needs into the
directory ``tmp`` and returns the command-line arguments; the output files a case could write
are ``tmp/out*``. ``python tests/bad_inputs.py`` runs them all (:func:`write_page`) and
rewrites the table of ``docs/bad_inputs.md``; ``tests/test_bad_inputs.py`` checks that every
one gets a single line on stderr, no traceback, a non-zero exit and no output file, and that
the table says what the command line says today.

Usage (from the repository's root)::

    python tests/bad_inputs.py [--docs docs]
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

TIMES = np.linspace(0.0, 1.0, 60)
#: The good demonstrations' queries.
DEMO_QUERIES = (0.5, 1.0, 1.5, 2.0)
GOOD_OBSTACLES = "[tdmp.Circle((0.0, 4.0), 0.8)]"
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


def _fit_demos(tmp: Path, method="lwr", **demos):
    """Fit the good problem on the good demonstrations with the arrays ``demos`` replaced."""
    _good_demos(tmp, **demos)
    return _fit(_problem(tmp), tmp, method=method)


def _fit_custom(tmp: Path, method="kr", **problem):
    """Fit a variant of the good problem file (:func:`_custom`'s settings)."""
    return _fit(_custom(tmp, **problem), tmp, method=method)


def _refine(problem: Path, tmp: Path, method: str):
    return ["refine", str(problem), "--method", method, "--out", str(tmp / "out.npz")]


def _model(tmp: Path) -> Path:
    from tdmp.app.cli import main

    problem = _setup(tmp)
    assert main(["fit", str(problem), "--method", "kr", "--out", str(tmp / "model.npz")]) == 0
    return tmp / "model.npz"


def _file_in_the_way(tmp: Path) -> Path:
    """A plain file where a command's output directory would go."""
    (tmp / "taken").write_text("a file, not a directory\n")
    return tmp / "taken"


def _generate(tmp: Path, model: Path, queries: str, *extra):
    (tmp / "queries.csv").write_text(queries)
    return ["generate", str(tmp / "problem.py"), str(model), "--queries",
            str(tmp / "queries.csv"), "--out", str(tmp / "out.npz"), *extra]


def _plot_queries(tmp: Path, queries: str, *extra):
    model = _model(tmp)
    (tmp / "queries.csv").write_text(queries)
    return ["plot", str(tmp / "problem.py"), str(model), "--queries", str(tmp / "queries.csv"),
            *extra, "--out", str(tmp / "out.png")]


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
    paths = _paths(DEMO_QUERIES)
    paths[1, 10, 0] = np.nan
    _good_demos(tmp, trajectories=paths)
    return _fit(_problem(tmp), tmp)


def case_times_not_increasing(tmp):
    times = TIMES.copy()
    times[30] = times[29]
    _good_demos(tmp, times=times)
    return _fit(_problem(tmp), tmp)


def case_single_demo_for_lwr(tmp):
    queries = np.array([[1.0]])
    _good_demos(tmp, queries=queries, trajectories=_paths([1.0]))
    return _fit(_problem(tmp), tmp)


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



# ---------------------------------------------------------------- files, limits and sweeps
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
            clearance="0.05", task_extra="", cost="", dmp="tdmp.DMP(n_basis=8)",
            demos=True) -> Path:
    """A variant of the good problem file; ``cost`` is the text of tdmp.TaskCost's
    arguments (none: the default cost)."""
    if cost:
        task_extra += f", cost=tdmp.TaskCost({cost})"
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


def _at_new_query(good: str, bad: str) -> str:
    """A problem function's text: ``good`` at the demonstrations' queries, ``bad`` at any
    other."""
    return f"lambda q: {good} if q[0] in {DEMO_QUERIES} else {bad}"


def _obstacles_raising(name: str, body: str) -> dict:
    """Settings of :func:`_custom` whose obstacles raise exception class ``name`` (its class
    body ``body``) at queries that are not a demonstration's."""
    return {"before": f"class {name}(Exception):\n{body}\ndef rocks(q):\n"
                      f"    if q[0] not in {DEMO_QUERIES}:\n        raise {name}()\n"
                      f"    return {GOOD_OBSTACLES}",
            "obstacles": "rocks"}


def _write_problem(tmp: Path, text: str) -> list[str]:
    (tmp / "problem.py").write_text(text)
    return _fit(tmp / "problem.py", tmp, method="kr")


def _sweep(tmp: Path, text: str, *extra) -> list[str]:
    (tmp / "sweep.toml").write_text(text)
    return ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "out"), "--quiet", *extra]


GOOD_SWEEP = "[sweep]\nproblems = ['boundary']\nmethods = ['kr']\n"


def _array_edit(key: str, function):
    """A change for :func:`_model_with`: array ``key`` of the model file becomes
    ``function(array)``."""
    return lambda arrays, meta: arrays.update({key: function(arrays[key])})


def _model_with(tmp: Path, change, digest: bool = True) -> list[str]:
    """A KR model whose file is rewritten by ``change(arrays, meta)``: with ``digest``, its
    digest made to match again (as a writer that got the structure wrong would), so that
    the checks behind the digest's are what the case reaches."""
    from tdmp.regression.model_file import model_digest
    from tdmp.util.io import from_json

    model = _model(tmp)
    with np.load(model) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays["meta"]))
    text = change(arrays, meta)
    if digest and not isinstance(text, str):
        meta.pop("digest", None)
        meta["digest"] = model_digest(from_json(meta), {key: value for key, value in
                                                        arrays.items() if key != "meta"})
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
def case_demos_empty_file(tmp):
    (tmp / "demos.npz").write_bytes(b"")
    return _fit(_problem(tmp), tmp, method="kr")


def case_demos_is_a_directory(tmp):
    (tmp / "demos.npz").mkdir()
    return _fit(_problem(tmp), tmp, method="kr")


# Model files valid as zips but wrong inside.
def case_model_is_a_directory(tmp):
    _setup(tmp)
    (tmp / "model.npz").mkdir()
    return _generate(tmp, tmp / "model.npz", "1.0\n")


def case_model_other_sample_times(tmp):
    model = _model(tmp)
    times = np.linspace(0.0, 1.0, 70)
    queries = np.array([[0.5], [1.0], [1.5], [2.0]])
    s = times**3 * (10 - 15 * times + 6 * times**2)
    # the good demonstrations' paths (clear of the circle), on other sample times
    paths = np.stack([np.stack([q * s + 1.5 * np.sin(np.pi * s) ** 2, 8.0 * s], axis=1)
                      for q in queries[:, 0]])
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



# ---------------------------------------------------------------- shapes, names and special files
def case_movements_one_dimensional_with_planar_obstacles(tmp):
    _good_demos(tmp, trajectories=_paths(DEMO_QUERIES)[:, :, :1])
    return _fit(_custom(tmp, start="np.zeros(1)", goal="lambda q: np.array([q[0]])"), tmp,
                method="kr")


def case_movements_three_dimensional_without_an_arm(tmp):
    paths = np.concatenate([_paths(DEMO_QUERIES), np.zeros((4, TIMES.size, 1))], 2)
    _good_demos(tmp, trajectories=paths)
    return ["refine", str(_custom(tmp, start="np.zeros(3)",
                                  goal="lambda q: np.array([q[0], 8.0, 0.0])")),
            "--method", "qp", "--out", str(tmp / "out.npz")]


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


def case_docs_page_not_utf8(tmp):
    from tdmp.app.experiments import markers

    (tmp / "docs").mkdir()
    begin, end = markers("regression")
    (tmp / "docs" / "regression.md").write_bytes(f"{begin}\n{end}\n".encode() + b"\xe9\xff")
    return ["experiment", "regression", "--out", str(tmp / "out"), "--docs", str(tmp / "docs")]


def case_docs_img_is_a_file(tmp):
    from tdmp.app.experiments import markers

    (tmp / "docs").mkdir()
    begin, end = markers("regression")
    (tmp / "docs" / "regression.md").write_text(f"{begin}\n{end}\n")
    (tmp / "docs" / "img").write_text("not a directory")
    return ["experiment", "regression", "--out", str(tmp / "out"), "--docs", str(tmp / "docs")]


#: The cases that are one call of the helpers above: name -> build(tmp).
ONE_CALL_CASES = {
    "demo out is a file": lambda tmp: ["demo", "--out", str(_file_in_the_way(tmp))],
    "bad dmp setting":
        lambda tmp: _fit(_setup(tmp, n_basis='0'), tmp),
    "bounds empty":
        lambda tmp: _fit_custom(tmp, bounds='[]'),
    "bounds huge":
        lambda tmp: _fit_custom(tmp, bounds='[(-1e308, 1e308)]', method="task"),
    "bounds nan":
        lambda tmp: _fit_custom(tmp, bounds="[(0.5, float('nan'))]"),
    "bounds reversed":
        lambda tmp: _fit(_setup(tmp, bounds='[(2.0, 0.5)]'), tmp),
    "bounds three columns":
        lambda tmp: _fit_custom(tmp, bounds="[(0.5, 1.0, 2.0)]"),
    "circle negative radius":
        lambda tmp: _fit_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), -1.0)]"),
    "circle radius beyond osqp infinity":
        lambda tmp: ["refine", str(_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), 1e40)]")),
                     "--method", "qp", "--out", str(tmp / "out.npz")],
    "circle radius huge":
        lambda tmp: _fit_custom(tmp, obstacles="[tdmp.Circle((0.0, 4.0), 1e300)]"),
    "clearance huge":
        lambda tmp: ["refine", str(_custom(tmp, clearance="1e300")), "--method", "qp", "--out",
                     str(tmp / "out.npz")],
    "clearance nan":
        lambda tmp: _fit_custom(tmp, clearance="float('nan')"),
    "demos complex":
        lambda tmp: _fit_demos(tmp, method="kr", trajectories=_paths(DEMO_QUERIES) * (1 + 1e-3j)),
    "demos inf query":
        lambda tmp: _fit_demos(tmp, queries=np.array([[0.5], [np.inf], [1.5], [2.0]])),
    "demos missing":
        lambda tmp: _fit(_problem(tmp, demos='missing.npz'), tmp),
    "demos no demonstrations":
        lambda tmp: _fit_demos(tmp, method="kr", queries=np.zeros((0, 1)),
                               trajectories=np.zeros((0, TIMES.size, 2))),
    "demos object array":
        lambda tmp: _fit_demos(tmp, method="kr",
                               queries=np.array([[0.5], [1.0], [None], [2.0]], dtype=object)),
    "demos one sample time":
        lambda tmp: _fit_demos(tmp, method="kr", trajectories=_paths(DEMO_QUERIES)[:, :1],
                               times=TIMES[:1]),
    "demos queries 3d":
        lambda tmp: _fit_demos(tmp, method="kr", queries=np.zeros((4, 1, 1))),
    "demos strings":
        lambda tmp: _fit_demos(tmp, method="kr", queries=np.array([["a"], ["b"], ["c"], ["d"]])),
    "demos too large to square":
        lambda tmp: _fit_demos(tmp, method="lwr", trajectories=_paths(DEMO_QUERIES) * 1e300),
    "demos zero dimensions":
        lambda tmp: _fit_demos(tmp, method="kr", trajectories=np.zeros((4, TIMES.size, 0))),
    "demos zero query dimensions":
        lambda tmp: _fit_demos(tmp, method="kr", queries=np.zeros((4, 0))),
    "dmp goal scaling not bool":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, goal_scaling='yes')"),
    "dmp huge n basis":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=200000)"),
    "dmp huge stiffness":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, stiffness=1e300)"),
    "dmp huge substeps":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, substeps=10**9)"),
    "dmp huge tau":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=1e300)"),
    "dmp tau nan":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=float('nan'))"),
    "dmp tiny tau":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, tau=1e-12)"),
    "dmp unknown setting":
        lambda tmp: _fit_custom(tmp, dmp="tdmp.DMP(n_basis=8, basis=8)"),
    "ellipse zero radius":
        lambda tmp: _fit_custom(tmp, obstacles="[tdmp.Ellipse((0.0, 4.0), (1.0, 0.0))]"),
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
        lambda tmp: _fit_custom(tmp, obstacles="[tdmp.Ellipse((1.0, 8.0), (6.0, 1.0))]",
                                method="task"),
    "goal raises at a new query":
        lambda tmp: _generate_with(tmp, goal=_at_new_query("np.array([q[0], 8.0])", "1 / 0")),
    "goal returns nan at a new query":
        lambda tmp: _generate_with(tmp, goal=_at_new_query("np.array([q[0], 8.0])",
                                                           "np.array([q[0], np.nan])")),
    "goal returns text at a new query":
        lambda tmp: _generate_with(tmp, goal=_at_new_query("np.array([q[0], 8.0])", "'north'")),
    "goal wrong length at a new query":
        lambda tmp: _generate_with(tmp, goal=_at_new_query("np.array([q[0], 8.0])",
                                                           "np.array([q[0], 8.0, 0.0])")),
    "missing required option":
        lambda tmp: ['fit', str(_setup(tmp)), '--method', 'kr'],
    "model array nan":
        lambda tmp: _model_with(tmp, _array_edit("fitted_targets", lambda a: a * np.nan)),
    "model bandwidth negative":
        lambda tmp: _model_with(tmp, _array_edit("fitted_bandwidth", lambda a: -a)),
    "model bandwidth zero":
        lambda tmp: _model_with(tmp, _array_edit("fitted_bandwidth", lambda a: np.zeros_like(a))),
    "model dims zero":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta.update(dim=0)),
    "model dmp params invalid":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta["dmp"].update(n_basis=-3)),
    "model edited after it was written":
        lambda tmp: _model_with(tmp, _array_edit("fitted_targets", lambda a: 3 * a),
                                digest=False),
    "model fitted info wrong type":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta.update(fitted=[1, 2])),
    "model meta a list":
        lambda tmp: _model_with(tmp, lambda arrays, meta: '[1, 2, 3]'),
    "model meta nested deep":
        lambda tmp: _model_with(tmp, lambda arrays, meta: "[" * 200000 + "]" * 200000),
    "model meta not json":
        lambda tmp: _model_with(tmp, lambda arrays, meta: '{not json'),
    "model method a list":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta.update(method=["kr"])),
    "model params unknown":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta["params"].update(kernel="gauss")),
    "model params wrong type":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta["params"].update(
            bandwidth_factor="wide")),
    "model queries disagree with targets":
        lambda tmp: _model_with(tmp, _array_edit("fitted_queries", lambda a: a[:2])),
    "model query dim absurd":
        lambda tmp: _model_with(tmp, lambda arrays, meta: meta.update(query_dim=10**10)),
    "model targets disagree with meta":
        lambda tmp: _model_with(tmp, _array_edit("fitted_targets", lambda a: a[:, :5])),
    "model times missing":
        lambda tmp: _model_with(tmp, lambda arrays, meta: arrays.pop("times")),
    "negative clearance":
        lambda tmp: _fit(_setup(tmp, clearance='-0.1'), tmp),
    "negative seed":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--seed", "-1", "--out",
                     str(tmp / "out.npz")],
    "obstacle of the base class":
        lambda tmp: _fit_custom(tmp, obstacles="[tdmp.Obstacle()]"),
    "obstacle subclass of the user":
        lambda tmp: _fit_custom(tmp, before="class Rock(tdmp.Obstacle):\n    pass",
                                obstacles="[Rock()]"),
    "obstacles a string":
        lambda tmp: _fit_custom(tmp, obstacles="'rocks'"),
    "obstacles exception whose str raises":
        lambda tmp: _generate_with(tmp, **_obstacles_raising(
            "Odd", "    def __str__(self):\n        raise RuntimeError('no')")),
    "obstacles exception without message":
        lambda tmp: _generate_with(tmp, **_obstacles_raising("Silent", "    pass")),
    "obstacles not obstacles at a new query":
        lambda tmp: _generate_with(tmp, obstacles=_at_new_query(GOOD_OBSTACLES, "['rock']")),
    "obstacles raise at a new query":
        lambda tmp: _generate_with(tmp, obstacles=_at_new_query(GOOD_OBSTACLES, "[][1]")),
    "out directory missing":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out",
                     str(tmp / "out" / "x.npz")],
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
    "plot out not a figure format":
        lambda tmp: ["plot", str(_setup(tmp)), "--out", str(tmp / "out.jpg")],
    "plot grid without a model":
        lambda tmp: ["plot", str(_setup(tmp)), "--grid", "5", "--out", str(tmp / "out.png")],
    "plot grid of one":
        lambda tmp: ["plot", str(_setup(tmp)), str(_model(tmp)), "--grid", "1", "--out",
                     str(tmp / "out.png")],
    "plot model missing":
        lambda tmp: ["plot", str(_setup(tmp)), str(tmp / "nowhere.npz"), "--out",
                     str(tmp / "out.png")],
    "plot queries of another dimension":
        lambda tmp: _plot_queries(tmp, "1.0,2.0\n"),
    "plot queries and grid":
        lambda tmp: _plot_queries(tmp, "1.0\n", "--grid", "5"),
    "plot out is the model":
        lambda tmp: ["plot", str(_setup(tmp)), str(_model(tmp).rename(tmp / "model.png")),
                     "--out", str(tmp / "model.png")],
    "plot unknown scenario":
        lambda tmp: ["plot", "singular_obstacles", "--out", str(tmp / "out.png")],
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
    "queries count mismatch":
        lambda tmp: _fit_demos(tmp, queries=np.array([[0.5], [1.0], [1.5]])),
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
    "refine variant contradicts the method":
        lambda tmp: ["refine", str(_setup(tmp)), "--method", "pibb", "--param", "variant=pi2",
                     "--out", str(tmp / "out.npz")],
    "fit param progress":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "task", "--param", "progress=false",
                     "--out", str(tmp / "out.npz")],
    "fit param parameters misspelt":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "task", "--param", "parameters=kernel",
                     "--out", str(tmp / "out.npz")],
    "fit kernels with fixed kernels":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "task", "--param", "parameters=kernels",
                     "--param", "optimise_kernels=false", "--out", str(tmp / "out.npz")],
    "fit kernel candidates zero":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "task", "--param",
                     "kernel_candidates=0", "--out", str(tmp / "out.npz")],
    "refine unknown method":
        lambda tmp: ["refine", str(_setup(tmp)), "--method", "cma", "--out", str(tmp / "out.npz")],
    "seed not an integer":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--seed", "1.5", "--out",
                     str(tmp / "out.npz")],
    "start dim vs demos":
        lambda tmp: _fit(_setup(tmp, start='np.zeros(3)'), tmp),
    "start raises at a new query":
        lambda tmp: _generate_with(tmp, start=_at_new_query("np.zeros(2)", "{}['missing']")),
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
    "task cost malformed via points":
        lambda tmp: _fit_custom(tmp, cost="via_points=[(0.5, 'x')]"),
    "task cost negative weight":
        lambda tmp: _fit_custom(tmp, cost="acceleration=-1.0"),
    "task goal function raises":
        lambda tmp: _refine(_custom(tmp, cost="task_goal=lambda q: q[5]"), tmp, "pibb"),
    "task goal three dimensional":
        lambda tmp: _refine(_custom(tmp, cost="task_goal=lambda q: np.zeros(3)"), tmp, "qp"),
    "task space not an arm":
        lambda tmp: _fit_custom(tmp, task_extra=", task_space='arm'"),
    "task start none":
        lambda tmp: _fit_custom(tmp, start='None'),
    "times as time spans":
        lambda tmp: _fit_demos(tmp, method="kr", times=(TIMES * 1000).astype("timedelta64[ms]")),
    "times far too short":
        lambda tmp: _fit_demos(tmp, method="kr", times=TIMES * 1e-300),
    "times length mismatch":
        lambda tmp: _fit_demos(tmp, times=TIMES[:-5]),
    "trajectories wrong ndim":
        lambda tmp: _fit_demos(tmp, trajectories=_paths(DEMO_QUERIES)[:, :, 0]),
    "unknown method":
        lambda tmp: _fit(_setup(tmp), tmp, method='sgd'),
    "unknown option":
        lambda tmp: ["fit", str(_setup(tmp)), "--method", "kr", "--out", str(tmp / "out.npz"),
                     "--verbose"],
    "via point three dimensional":
        lambda tmp: _fit_custom(tmp, cost="via_points=[(0.5, (1, 1, 1))]"),
    "via point time nan":
        lambda tmp: _fit_custom(tmp, task_extra=", cost=tdmp.TaskCost(via_points=[(float('nan'), "
                                                 "(1, 1))])"),
    "via points function raises":
        lambda tmp: _refine(_custom(tmp, cost="via_points=lambda q: 1 / 0"), tmp, "qp"),
    "via points function returns junk":
        lambda tmp: _refine(_custom(tmp, cost="via_points=lambda q: [(0.5,)]"), tmp, "qp"),
}

def _recording(tmp: Path, name: str, rows: list[str]) -> Path:
    """A CSV recording: a header naming t, x and y, then ``rows``."""
    (tmp / name).write_text("t,x,y\n" + "\n".join(rows) + "\n")
    return tmp / name


_GOOD_ROWS = [f"{0.01 * i:.2f},{0.01 * i:.4f},{0.005 * i:.4f}" for i in range(30)]


def _import(tmp: Path, *recordings: Path, queries: str = "0\n1\n", extra=()):
    (tmp / "queries.csv").write_text(queries)
    return ["import", *map(str, recordings), "--queries", str(tmp / "queries.csv"), "--out",
            str(tmp / "out.npz"), *extra]


def case_import_time_backwards(tmp):
    rows = list(_GOOD_ROWS)
    rows[5], rows[6] = rows[6], rows[5]
    return _import(tmp, _recording(tmp, "a.csv", _GOOD_ROWS), _recording(tmp, "b.csv", rows))


def case_import_nan_sample(tmp):
    rows = list(_GOOD_ROWS)
    rows[3] = "0.03,nan,0.0"
    return _import(tmp, _recording(tmp, "a.csv", _GOOD_ROWS), _recording(tmp, "b.csv", rows))


def case_import_one_sample(tmp):
    return _import(tmp, _recording(tmp, "a.csv", _GOOD_ROWS),
                   _recording(tmp, "b.csv", _GOOD_ROWS[:1]))


def case_import_no_time_column(tmp):
    (tmp / "b.csv").write_text("x,y\n0,0\n1,1\n")
    return _import(tmp, _recording(tmp, "a.csv", _GOOD_ROWS), tmp / "b.csv")


def case_import_queries_count(tmp):
    return _import(tmp, _recording(tmp, "a.csv", _GOOD_ROWS), queries="0\n1\n2\n")


def case_import_not_a_bag(tmp):
    bag = tmp / "take.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    return _import(tmp, bag, queries="0\n", extra=("--topic", "/hand"))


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

    from tdmp.app.cli import main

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


#: The lines that enclose the table in docs/bad_inputs.md.
PAGE_MARKERS = ("<!-- table: python tests/bad_inputs.py (regenerated, do not edit) -->",
                "<!-- end of table: python tests/bad_inputs.py -->")


def table() -> str:
    """Run every case and return the table. A case that is not handled cleanly (exit 0, an
    output file left, or not one line) stops the run with its name."""
    rows = ["| bad input | command | exit | output file | message |", "|---|---|---|---|---|"]
    for name, build in CASES.items():
        command, code, written, message = run_case(build)
        if code in (0, None) or written or len(message.splitlines()) != 1:
            raise SystemExit(f"bad input {name!r} is not handled cleanly (exit {code}, "
                             f"output {written}, message {message!r})")
        rows.append(table_row(name, command, code, written, message))
    return "\n".join(rows) + "\n"


def write_page(docs: Path) -> Path:
    """Rewrite the table between :data:`PAGE_MARKERS` in ``docs/bad_inputs.md``."""
    page = Path(docs) / "bad_inputs.md"
    text = page.read_text(encoding="utf-8")
    begin, end = PAGE_MARKERS
    head, rest = text.split(begin)
    page.write_text(f"{head}{begin}\n{table().strip()}\n{end}{rest.split(end)[1]}",
                    encoding="utf-8")
    return page


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Rewrite docs/bad_inputs.md's table.")
    parser.add_argument("--docs", default=str(Path(__file__).resolve().parent.parent / "docs"))
    page = write_page(Path(parser.parse_args().docs))
    print(f"{len(CASES)} bad inputs, each one line and no output file: {page}")
