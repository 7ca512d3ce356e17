import subprocess
import sys

import numpy as np
import pytest
from helpers import segment_circle_clearance

import tdmp
from tdmp.app.cli import main

PROBLEM = '''
from pathlib import Path
import numpy as np
import tdmp

def path(q, times):
    s = times**3 * (10 - 15 * times + 6 * times**2)
    bump = np.sin(np.pi * s) ** 2
    return np.stack([q * s + 0.8 * np.sin(q) * bump, 6.0 * s + 0.3 * q**2 * bump], axis=1)

TIMES = np.linspace(0.0, 1.0, 120)
TRAIN = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.9, 3.0])
if not Path(__file__).with_name("demos.npz").exists():
    tdmp.Demonstrations(TRAIN[:, None], np.stack([path(q, TIMES) for q in TRAIN]),
                        TIMES).save(Path(__file__).with_name("demos.npz"))
problem = tdmp.Problem(
    dmp=tdmp.DMP(n_basis=15),
    task=tdmp.Task(start=np.zeros(2), goal=lambda q: path(q[0], TIMES)[-1],
                   obstacles=[tdmp.Circle(center=(3.5, 3.0), radius=0.5)],
                   query_bounds=[(0.0, 3.0)], clearance=0.05),
    demos=tdmp.Demonstrations.load(Path(__file__).with_name("demos.npz")),
)
'''


@pytest.fixture
def workdir(tmp_path):
    (tmp_path / "problem.py").write_text(PROBLEM)
    (tmp_path / "queries.csv").write_text("# goal x\n0.3\n1.2\n\n2.0\n2.6\n")
    return tmp_path


def run(*args):
    return main([str(a) for a in args])


def truth(q, times):
    s = times**3 * (10 - 15 * times + 6 * times**2)
    bump = np.sin(np.pi * s) ** 2
    return np.stack([q * s + 0.8 * np.sin(q) * bump, 6.0 * s + 0.3 * q**2 * bump], axis=1)


def test_fit_generate_contract_and_lwr_beats_kr(workdir, capsys):
    errors = {}
    for method in ("kr", "lwr"):
        model = workdir / f"{method}.npz"
        assert run("fit", workdir / "problem.py", "--method", method, "--out", model) == 0
        out = workdir / f"gen_{method}.npz"
        assert run("generate", workdir / "problem.py", model, "--queries",
                   workdir / "queries.csv", "--out", out) == 0
        data = np.load(out)
        n, t = 4, 120
        assert data["queries"].shape == (n, 1) and data["times"].shape == (t,)
        assert data["trajectories"].shape == (n, t, 2)
        np.testing.assert_array_equal(data["task_trajectories"], data["trajectories"])
        assert data["model_index"].dtype.kind == "i" and np.all(data["model_index"] == 0)
        # clearance recomputed independently: the segments between samples, in closed form
        paths = data["trajectories"]
        clearance = segment_circle_clearance(paths, (3.5, 3.0), 0.5)
        np.testing.assert_allclose(data["min_clearance"], clearance, atol=1e-6)
        expected = np.stack([truth(q, data["times"]) for q in data["queries"][:, 0]])
        errors[method] = np.abs(paths - expected).max(axis=(1, 2)).mean()
    assert errors["lwr"] < 0.5 * errors["kr"]
    assert "wrote" in capsys.readouterr().out


def test_out_of_bounds_queries_warn_or_refuse(workdir, capsys):
    model = workdir / "m.npz"
    run("fit", workdir / "problem.py", "--method", "kr", "--out", model)
    (workdir / "far.csv").write_text("-1.0\n1.0\n4.0\n")
    assert run("generate", workdir / "problem.py", model, "--queries", workdir / "far.csv",
               "--out", workdir / "g.npz") == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 of 3 queries lie outside query_bounds" in err[0]
    assert run("generate", workdir / "problem.py", model, "--queries", workdir / "far.csv",
               "--out", workdir / "strict.npz", "--strict") == 2
    assert not (workdir / "strict.npz").exists()
    assert "--strict" in capsys.readouterr().err


@pytest.mark.parametrize("args, match", [
    (["fit", "missing.py", "--method", "kr", "--out", "m.npz"], "no such problem file"),
    (["generate", "problem.py", "missing.npz", "--queries", "queries.csv", "--out", "g.npz"],
     "no such model file"),
    (["generate", "problem.py", "{model}", "--queries", "bad.csv", "--out", "g.npz"],
     "bad.csv:1: expected 1 value"),
    (["generate", "problem.py", "queries.csv", "--queries", "queries.csv", "--out", "g.npz"],
     "not a readable model file"),
])
def test_bad_input_one_line_no_output(workdir, capsys, monkeypatch, args, match):
    monkeypatch.chdir(workdir)
    run("fit", "problem.py", "--method", "kr", "--out", "model.npz")
    capsys.readouterr()
    (workdir / "bad.csv").write_text("1.0,2.0\n")
    assert run(*[a.replace("{model}", "model.npz") for a in args]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err
    assert not (workdir / "g.npz").exists() and not (workdir / "m.npz").exists()


def test_unknown_method_is_one_line():
    result = subprocess.run([sys.executable, "-m", "tdmp", "fit", "p.py", "--method",
                             "magic", "--out", "m.npz"], capture_output=True, text=True)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "invalid choice: 'magic'" in lines[0]


def test_model_from_another_problem_is_refused(workdir, tmp_path, capsys):
    model = workdir / "m.npz"
    run("fit", workdir / "problem.py", "--method", "lwr", "--out", model)
    other = tdmp.scenarios.scenario_path("boundary")
    assert run("generate", other, model, "--queries", workdir / "queries.csv",
               "--out", workdir / "g.npz") == 2
    err = capsys.readouterr().err
    assert "was fitted on another problem" in err and "DMP" in err


def test_task_method_end_to_end(workdir, capsys):
    model = workdir / "task.npz"
    assert run("fit", workdir / "problem.py", "--method", "task", "--out", model) == 0
    assert "minimum clearance" in capsys.readouterr().out
    (workdir / "dense.csv").write_text("\n".join(f"{q:.4f}" for q in np.linspace(0, 3, 61)))
    out = workdir / "gen_task.npz"
    assert run("generate", workdir / "problem.py", model, "--queries", workdir / "dense.csv",
               "--out", out) == 0
    data = np.load(out)
    clearance = np.min(np.linalg.norm(data["trajectories"] - (3.5, 3.0), axis=2), axis=1) - 0.5
    assert clearance.min() >= 0.05


def test_generate_reports_how_far_the_movements_end_from_the_task_goal(workdir, capsys):
    """The DMP ends at its goal (path(q)'s end, (q, 6)); a task_goal 0.1 beside it is
    missed by exactly 0.1 at every query: in the file and in the printed line."""
    text = PROBLEM.replace("query_bounds=[(0.0, 3.0)], clearance=0.05)",
                           "query_bounds=[(0.0, 3.0)], clearance=0.05, cost=tdmp.TaskCost("
                           "task_goal=lambda q: np.array([q[0] + 0.1, 6.0])))")
    assert text != PROBLEM
    (workdir / "problem.py").write_text(text)
    model, out = workdir / "lwr.npz", workdir / "gen.npz"
    assert run("fit", workdir / "problem.py", "--method", "lwr", "--out", model) == 0
    assert run("generate", workdir / "problem.py", model, "--queries",
               workdir / "queries.csv", "--out", out) == 0
    np.testing.assert_allclose(np.load(out)["task_goal_error"], 0.1, atol=1e-9)
    assert "they end 0.1 from the task_goal at the median, 0.1 at most" in \
        capsys.readouterr().out
