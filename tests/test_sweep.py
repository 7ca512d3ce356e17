import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tdmp
from tdmp.app.sweep import load_sweep, read_results, run_sweep

SWEEP = """
[sweep]
problems = ["boundary", "irregular"]
methods = ["kr", "lwr"]
seeds = [0, 1]
grid = 31

[params.lwr]
n_kernels = [2, 3]
"""


def write_sweep(tmp_path, text=SWEEP):
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


def comparable(records):
    """Results without wall times, by task key."""
    return {r["key"]: {k: v for k, v in r.items() if k != "fit_seconds"} for r in records}


def test_load_sweep_expands_the_grid(tmp_path):
    tasks = load_sweep(write_sweep(tmp_path))
    # 2 problems x (kr + lwr with 2 settings); KR and LWR are deterministic, so the two seeds
    # do not multiply them (they would write the same result twice).
    assert len(tasks) == 2 * 3
    assert {t.seed for t in tasks} == {0}
    assert len({t.key for t in tasks}) == len(tasks)
    assert {dict(t.params).get("n_kernels") for t in tasks if t.method == "lwr"} == {2, 3}
    switching = load_sweep(write_sweep(tmp_path, "[sweep]\nproblems = ['boundary']\n"
                                                 "methods = ['kr', 'switching']\n"
                                                 "seeds = [0, 1, 2]\n"))
    assert sorted((t.method, t.seed) for t in switching) == [
        ("kr", 0), ("switching", 0), ("switching", 1), ("switching", 2)]


@pytest.mark.parametrize("text, message", [
    ("[sweep]\nproblems = ['boundary']\nmethods = ['sgd']\n", "unknown method"),
    ("[sweep]\nproblems = ['nowhere']\nmethods = ['kr']\n", "neither a scenario"),
    ("[sweep]\nproblems = ['boundary']\nmethods = ['lwr']\n[params.lwr]\nkernels = 3\n",
     "unknown setting"),
    ("[sweep]\nproblems = ['boundary']\nmethods = ['kr']\nworkers = 2\n", "unknown key"),
    ("[sweep]\nproblems = 'boundary'\nmethods = ['kr']\n", "non-empty list"),
    ("[sweep\n", "not a valid TOML"),
    ("[other]\n", "unknown table"),
])
def test_bad_sweep_files_get_one_line_errors(tmp_path, text, message):
    with pytest.raises(tdmp.TdmpError, match=message) as info:
        load_sweep(write_sweep(tmp_path, text))
    assert "\n" not in str(info.value)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_random_bytes_are_rejected_cleanly(tmp_path, data):
    path = tmp_path / "random.toml"
    path.write_bytes(data)
    try:
        load_sweep(path)
    except tdmp.TdmpError as exc:
        assert "\n" not in str(exc)


def test_torn_last_line_is_rerun_and_every_task_appears_once(tmp_path):
    tasks = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    run_sweep(tasks[:3], out, progress=False)
    with open(out / "results.jsonl", "a") as handle:
        handle.write('{"key": "torn')                     # what a kill mid-write leaves
    results = run_sweep(tasks, out, progress=False)
    keys = [r["key"] for r in results]
    assert sorted(keys) == sorted(t.key for t in tasks)
    assert all(line.endswith("}") for line in (out / "results.jsonl").read_text().splitlines())


def slow_sweep(tmp_path):
    # Slow enough per task (a dense grid to generate and check) that a kill after the
    # first two results lands part-way.
    return write_sweep(tmp_path, """
[sweep]
problems = ["boundary", "irregular", "several_obstacles"]
methods = ["lwr"]
grid = 20001

[params.lwr]
ridge = [1e-8, 1e-7, 1e-6, 1e-5]
""")


def _default_sigint():
    # A child inherits SIGINT's disposition and mask: ignored in a background job of a
    # non-interactive shell (Python then installs no KeyboardInterrupt handler), and in the
    # whole suite something before this test left it so (the sweep ran to its end after the
    # signal, in CI only). The sweep under test must see SIGINT as a user's Ctrl-C.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def run_cli(args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "tdmp", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint,
                            **kwargs)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_interrupted_sweep_resumes_with_every_task_once(tmp_path, sig):
    sweep = slow_sweep(tmp_path)
    tasks = load_sweep(sweep)
    out = tmp_path / "out"
    process = run_cli(["sweep", str(sweep), "--out", str(out), "--quiet"])
    results = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if results.exists() and len(read_results(results)) >= 2:
            break
        time.sleep(0.05)
    status = Path(f"/proc/{process.pid}/status")
    signals = ([line for line in status.read_text().splitlines() if line.startswith("Sig")]
               if status.exists() else [])
    process.send_signal(sig)
    _, err = process.communicate(timeout=60)
    partial = read_results(results)
    assert 2 <= len(partial) < len(tasks), ("the sweep must be killed part-way; its "
                                             f"signal state: {signals}; stderr: {err[-500:]}")
    if sig == signal.SIGINT:
        assert process.returncode == 130 and "rerun" in err
    rerun = run_cli(["sweep", str(sweep), "--out", str(out), "--quiet"])
    rerun.communicate(timeout=300)
    assert rerun.returncode == 0
    final = read_results(results)
    keys = [r["key"] for r in final]
    assert len(keys) == len(set(keys)) == len(tasks)
    assert set(keys) == {t.key for t in tasks}
    # What finished before the interruption was kept as it was.
    assert comparable(partial).items() <= comparable(final).items()


def test_dask_local_cluster_gives_the_same_results_as_local_processes(tmp_path):
    distributed = pytest.importorskip("distributed")
    tasks = load_sweep(write_sweep(tmp_path))
    local = run_sweep(tasks, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_sweep(tasks, tmp_path / "dask", scheduler=cluster.scheduler_address,
                           progress=False)
    assert comparable(local) == comparable(remote)
    assert all(r["status"] == "ok" for r in local)


def test_cli_sweep_reports_and_writes_jsonl(tmp_path):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    process = run_cli(["sweep", str(sweep), "--out", str(out), "--workers", "2", "--quiet"],
                      env=os.environ | {"PYTHONWARNINGS": "ignore"})
    stdout, _ = process.communicate(timeout=300)
    assert process.returncode == 0 and "6 of 6 tasks" in stdout
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {r["method"] for r in records} == {"kr", "lwr"}
