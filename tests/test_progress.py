"""Progress on stderr (issue 31): lines while a long fit runs, ``--quiet``, ``progress=``
in Python (off by default), and that it changes nothing in what is fitted."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from helpers import planar_problem

import tdmp
from tdmp.app.cli import main
from tdmp.util.progress import Progress


def test_a_long_fit_prints_progress_while_it_runs(tmp_path):
    """`tdmp fit` of model switching on the 2-D outlier scenario (over 3 s here): its
    progress lines reach stderr as they happen, spread over the fit and well before its
    final line, which alone goes to stdout."""
    out = tmp_path / "model.npz"
    process = subprocess.Popen(
        [sys.executable, "-m", "tdmp", "fit", str(tdmp.scenarios.scenario_path(
            "ellipse_outlier")), "--method", "switching", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    arrivals = {"out": [], "err": []}

    def read(stream, into):
        for line in stream:
            into.append((time.perf_counter(), line.rstrip("\n")))

    readers = [threading.Thread(target=read, args=(process.stdout, arrivals["out"])),
               threading.Thread(target=read, args=(process.stderr, arrivals["err"]))]
    for reader in readers:
        reader.start()
    process.wait(timeout=300)
    for reader in readers:
        reader.join()
    assert process.returncode == 0
    lines = [text for _, text in arrivals["err"]]
    assert any(line.startswith("switching: EM round 1:") for line in lines), lines
    assert any(line.startswith("switching: checked ") for line in lines), lines
    assert all(line.startswith("switching: ") for line in lines), lines
    # written as they happened, not at exit: spread over the fit, before its final line
    (finished, final), = arrivals["out"]
    first, last = arrivals["err"][0][0], arrivals["err"][-1][0]
    assert last - first > 0.5 and finished - first > 0.5, (first, last, finished, lines)
    assert final.startswith("fitted switching on 25 demonstrations in ")


@pytest.fixture
def problem_file(tmp_path):
    # an obstacle the demonstrations pass clear of (between their samples too): the fit's
    # progress lines are then all it writes to stderr
    problem = planar_problem(np.linspace(0.0, 3.0, 5), tdmp.Circle(center=(1.6, 4.0),
                                                                    radius=0.5))
    problem.demos.save(tmp_path / "demos.npz")
    (tmp_path / "problem.py").write_text(
        "from pathlib import Path\nimport numpy as np\nimport tdmp\n"
        "task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]),\n"
        "                 obstacles=[tdmp.Circle(center=(1.6, 4.0), radius=0.5)],\n"
        "                 query_bounds=[(0.0, 3.0)], clearance=0.05)\n"
        "problem = tdmp.Problem(tdmp.DMP(n_basis=10), task,\n"
        "    tdmp.Demonstrations.load(Path(__file__).with_name('demos.npz')))\n")
    return tmp_path / "problem.py"


@pytest.mark.parametrize("method, first", [("task", "task fit: "), ("switching", "switching: ")])
def test_quiet_leaves_only_the_final_line(problem_file, tmp_path, capsys, method, first):
    loud, quiet = tmp_path / "loud.npz", tmp_path / "quiet.npz"
    assert main(["fit", str(problem_file), "--method", method, "--out", str(loud)]) == 0
    said = capsys.readouterr()
    assert said.err and all(line.startswith(first) for line in said.err.splitlines())
    assert len(said.out.strip().splitlines()) == 1
    assert main(["fit", str(problem_file), "--method", method, "--quiet", "--out",
                 str(quiet)]) == 0
    said = capsys.readouterr()
    assert said.err == ""
    assert len(said.out.strip().splitlines()) == 1 and said.out.startswith(f"fitted {method}")
    # and the two model files hold the same model: progress is not a setting of it
    with np.load(loud) as a, np.load(quiet) as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            if key != "meta":
                assert np.array_equal(a[key], b[key]), key
    assert same_model_settings(loud, quiet)


def same_model_settings(a, b) -> bool:
    import json

    def settings(path):
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
        models = [m["params"] for m in meta["fitted"].get("models", [])]
        return meta["params"], models

    return settings(a) == settings(b) and "progress" not in settings(a)[0]


def test_progress_is_a_setting_off_by_default_that_changes_nothing(capsys):
    # an obstacle the demonstrations pass clear of (between their samples too): the fit's
    # progress lines are then all it writes to stderr
    problem = planar_problem(np.linspace(0.0, 3.0, 5), tdmp.Circle(center=(1.6, 4.0),
                                                                    radius=0.5))
    for cls in (tdmp.TaskOrientedRegression, tdmp.ModelSwitching):
        assert cls().get_params()["progress"] is False
        silent = cls().fit(problem)
        assert capsys.readouterr().err == ""
        loud = cls(progress=True).fit(problem)
        assert capsys.readouterr().err
        assert "progress" not in loud.model_params()
        assert loud.set_params(progress=False) is loud and loud.progress is False
        grid = np.linspace(0.0, 3.0, 31)[:, None]
        assert np.array_equal(silent.predict_weights(grid), loud.predict_weights(grid))
        with pytest.raises(tdmp.TdmpError, match="progress: expected True or False"):
            cls(progress="yes")
    with pytest.raises(tdmp.TdmpError, match="task_options progress"):
        tdmp.ModelSwitching(task_options={"progress": True})


def test_planning_says_n_of_m_on_stderr(capsys):
    task = tdmp.Task(start=np.zeros(2), goal=lambda q: np.array([q[0], 8.0]),
                     obstacles=[tdmp.Circle(center=(0.0, 4.0), radius=1.0)],
                     query_bounds=[(-1.0, 1.0)], clearance=0.1)
    times = np.linspace(0.0, 1.0, 40)
    queries = np.array([[-1.0], [1.0]])
    tdmp.plan_demonstrations(task, queries, times, waypoints=lambda q: [(2.0, 4.0)])
    assert capsys.readouterr().err == ""
    tdmp.plan_demonstrations(task, queries, times, waypoints=lambda q: [(2.0, 4.0)],
                             progress=True)
    said = capsys.readouterr()
    assert said.out == ""
    assert said.err.splitlines()[0].startswith("planning: planned 1 of 2, query (-1); ")
    assert said.err.splitlines()[1].startswith("planning: planned 2 of 2, query (1); ")


def test_refinement_progress_as_a_flag_or_a_function(capsys):
    problem = planar_problem(np.linspace(0.0, 3.0, 3), tdmp.Circle(center=(0.4, 4.0),
                                                                    radius=0.5))
    calls = []
    from tdmp.refine.demonstrations import refine_demonstrations

    refine_demonstrations(problem, tdmp.QPRefinement(), progress=lambda d, m: calls.append(
        (d, m)))
    assert calls == [(1, 3), (2, 3), (3, 3)]
    refine_demonstrations(problem, tdmp.QPRefinement(), progress=True)
    assert capsys.readouterr().out == ""    # a fast loop says nothing, and never on stdout


class _Stream:
    """A stderr stand-in that says whether it is a terminal."""

    def __init__(self, terminal: bool):
        self.terminal, self.text = terminal, []

    def isatty(self):
        return self.terminal

    def write(self, text):
        self.text.append(text)

    def flush(self):
        pass


def test_counters_are_lines_off_a_terminal_and_a_bar_on_one(monkeypatch):
    stream = _Stream(terminal=False)
    monkeypatch.setattr(sys, "stderr", stream)
    with Progress(True, "step", interval=0.0).counter(3, "done", "item") as counter:
        for i in range(3):
            counter.update(note=f"item {i}")
    lines = "".join(stream.text).splitlines()
    assert [line.split(";")[0] for line in lines] == [
        "step: done 1 of 3, item 0", "step: done 2 of 3, item 1", "step: done 3 of 3, item 2"]
    # rate-limited: a fast loop with the default interval writes nothing at all
    stream.text.clear()
    with Progress(True, "step").counter(100, "done") as counter:
        for _ in range(100):
            counter.update()
    assert stream.text == []
    # on a terminal a tqdm bar, cleared at the end (carriage returns, no finished lines)
    terminal = _Stream(terminal=True)
    monkeypatch.setattr(sys, "stderr", terminal)
    with Progress(True, "step").counter(3, "done") as counter:
        for _ in range(3):
            counter.update()
    written = "".join(terminal.text)
    assert "step: done" in written and "\r" in written
    # disabled: nothing, whatever the stream
    terminal.text.clear()
    with Progress(False, "step", interval=0.0).counter(3, "done") as counter:
        counter.update(3)
    Progress(False, "step").line("never")
    assert terminal.text == []


def test_nested_steps_speak_only_after_a_silence(monkeypatch):
    stream = _Stream(terminal=False)
    monkeypatch.setattr(sys, "stderr", stream)
    outer = Progress(True, "outer", interval=60.0)
    outer.line("first")
    inner = outer.nested("inner")
    assert inner.line("too soon") is False
    assert outer.nested("loud", quiet=False).line("always") is True
    eager = Progress(True, "outer", interval=0.0).nested("inner")
    assert eager.line("after silence") is True
    assert "".join(stream.text).splitlines() == ["outer: first", "outer: loud: always",
                                                 "outer: inner: after silence"]
