"""Signals and the filesystem: what the catalogue of bad inputs cannot drive from argv alone."""

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bad_inputs import _custom, _model, _setup

from tdmp.app.cli import main


def test_written_files_get_the_umask_mode(tmp_path):
    problem = _setup(tmp_path)
    previous = os.umask(0o027)
    try:
        assert main(["fit", str(problem), "--method", "kr", "--out",
                     str(tmp_path / "m.npz")]) == 0
    finally:
        os.umask(previous)
    assert (tmp_path / "m.npz").stat().st_mode & 0o777 == 0o640


def test_problem_file_that_changes_directory_does_not_move_the_output(tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _custom(tmp_path, before=f"import os\nos.chdir({str(elsewhere)!r})")
    monkeypatch.chdir(tmp_path)
    try:
        assert main(["fit", "problem.py", "--method", "kr", "--out", "m.npz"]) == 0
    finally:
        os.chdir(tmp_path)
    assert (tmp_path / "m.npz").is_file() and not (elsewhere / "m.npz").exists()


def test_sigterm_while_writing_leaves_no_file(tmp_path, monkeypatch, capsys):
    """SIGTERM arrives in the middle of writing the output: exit 143, one line, neither the
    output nor the temporary file is left."""
    problem = _setup(tmp_path)
    real_savez = np.savez

    def savez_then_terminated(handle, **arrays):
        handle.write(b"x" * 100000)                  # part of the file is on disk
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)                              # the handler runs here
        real_savez(handle, **arrays)

    monkeypatch.setattr("tdmp.util.io.np.savez", savez_then_terminated)
    code = main(["fit", str(problem), "--method", "kr", "--out", str(tmp_path / "m.npz")])
    assert code == 143
    assert capsys.readouterr().err.strip() == "tdmp fit: terminated"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.npz", "problem.py"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL   # restored


def test_file_size_limit_is_one_line_and_no_file(tmp_path):
    """`ulimit -f`: the write fails with EFBIG (Python ignores SIGXFSZ)."""
    model = _model(tmp_path)
    (tmp_path / "queries.csv").write_text("\n".join(str(q) for q in np.linspace(0.6, 1.9, 3000)))

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    result = subprocess.run(
        [sys.executable, "-m", "tdmp", "generate", str(tmp_path / "problem.py"), str(model),
         "--queries", str(tmp_path / "queries.csv"), "--out", str(tmp_path / "big.npz")],
        capture_output=True, text=True, preexec_fn=limit, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0] and "nothing written" in lines[0]
    assert not (tmp_path / "big.npz").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory_is_one_line(tmp_path):
    problem = _setup(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        result = subprocess.run([sys.executable, "-m", "tdmp", "fit", str(problem),
                                 "--method", "kr", "--out", str(locked / "m.npz")],
                                capture_output=True, text=True, timeout=120)
    finally:
        locked.chmod(0o755)
    assert result.returncode == 2 and "cannot write here" in result.stderr
    assert list(locked.iterdir()) == []


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigterm_to_a_sweep_stops_its_workers(tmp_path):
    sweep = tmp_path / "sweep.toml"   # task fits: several seconds each
    sweep.write_text("[sweep]\nproblems = ['ellipse_outlier', 'singular_obstacle']\n"
                     "methods = ['task']\nseeds = [0, 1, 2, 3]\n")
    process = subprocess.Popen([sys.executable, "-m", "tdmp", "sweep", str(sweep), "--out",
                                str(tmp_path / "out"), "--quiet", "--workers", "2"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        workers = set()
        while time.time() < deadline and len(workers) < 2:
            workers = {pid for pid in _children(process.pid) if _alive(pid)}
            time.sleep(0.2)
        assert len(workers) >= 2, "the sweep's workers did not start"
        time.sleep(2.0)                              # the workers are computing
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 143 and "terminated" in err and "rerun" in err
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.2)
    assert not [pid for pid in workers if _alive(pid)], "workers outlived the sweep"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_stdout_is_one_line(tmp_path):
    problem = _setup(tmp_path)
    with open("/dev/full", "w") as full:
        result = subprocess.run([sys.executable, "-m", "tdmp", "fit", str(problem),
                                 "--method", "kr", "--out", str(tmp_path / "m.npz")],
                                stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "cannot print" in lines[0], lines


def test_sweep_whose_worker_dies_says_so_instead_of_waiting(tmp_path):
    (tmp_path / "dying.py").write_text(
        "import os\nimport tdmp\n"
        "problem = tdmp.load_problem(tdmp.scenarios.scenario_path('boundary'))\n"
        "goal = problem.task.goal\n"
        "def dying_goal(q):\n"
        "    if q[0] not in problem.demos.queries[:, 0]:\n"
        "        os._exit(7)\n"
        "    return goal(q)\n"
        "problem.task.goal = dying_goal\n")
    (tmp_path / "sweep.toml").write_text("[sweep]\nproblems = ['dying.py']\nmethods = ['kr']\n")
    result = subprocess.run([sys.executable, "-m", "tdmp", "sweep",
                             str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "out"),
                             "--quiet"], capture_output=True, text=True, timeout=120)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "worker process died" in lines[0]
