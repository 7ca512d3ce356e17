"""Benchmark: what a fresh process pays before its first answer (issue 31, cold start).

Each row is measured in new processes, the median over ``--repeats`` runs, every row (and
with ``--before``, every row of both versions) interleaved within each round so that load on
the shared machine hits them alike:

* ``python -c pass``: the interpreter alone;
* ``tdmp --help``: the command line's parser (imports numpy);
* ``tdmp fit PROBLEM --method kr`` and ``--method lwr`` on a shipped problem (load the
  problem file, imitate, fit, write the model);
* the first rollout of a fresh process (``import tdmp`` and one ``DMP.rollout`` of 1000
  samples, its map built), timed inside the process, beside the process's wall time.

It also lists the heavy modules (CasADi, OSQP, quadprog, cvxpy, Pinocchio, scipy.signal,
scipy.optimize, scipy.linalg, matplotlib) a KR fit and an LWR fit import, and what ``tdmp fit
--method kr`` reports as its fit time.

``--before DIR`` measures a checkout of another tdmp as well (``git archive COMMIT tdmp
problems | tar -x -C DIR``; it runs with ``PYTHONPATH=DIR`` and this interpreter).

Usage::

    python scripts/bench_cold_start.py [--repeats 9] [--problem irregular] [--before DIR]
        [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEAVY = ("casadi", "osqp", "quadprog", "cvxpy", "pinocchio", "scipy.signal", "scipy.optimize",
         "scipy.linalg", "matplotlib")

FIRST_ROLLOUT = """
import time
started = time.perf_counter()
import numpy as np
import tdmp
imported = time.perf_counter()
times = np.linspace(0.0, 1.0, 1000)
dmp = tdmp.DMP(n_basis=25)
dmp.rollout(np.zeros((2, 25)), np.zeros(2), np.ones(2), times)
done = time.perf_counter()
print(imported - started, done - imported)
"""

IMPORTED = """
import sys
from tdmp.app.cli import main
status = main(sys.argv[1:])
heavy = [m for m in {heavy!r} if m in sys.modules]
print("HEAVY", ",".join(heavy) or "-", file=sys.stderr)
"""


def command_line() -> list[str]:
    """How users start tdmp: the installed script beside this interpreter, else -m."""
    script = Path(sys.executable).with_name("tdmp")
    return [str(script)] if script.exists() else [sys.executable, "-m", "tdmp"]


def run(argv: list[str], env: dict, cwd: Path) -> tuple[float, subprocess.CompletedProcess]:
    # In a directory of its own: `python -c` puts the working directory first on sys.path,
    # and a checkout's tdmp/ there would shadow the version measured.
    started = time.perf_counter()
    result = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=cwd)
    seconds = time.perf_counter() - started
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed: {result.stderr.strip()}")
    return seconds, result


def measure(versions: dict, problem: str, repeats: int, work: Path) -> dict:
    """Per version: the samples of every row, the heavy modules and the reported fit."""
    tdmp = command_line()
    plans, quiets = {}, {}
    for version, env in versions.items():
        # an older tdmp has no --quiet
        help_text = run(tdmp + ["fit", "--help"], env, work)[1].stdout
        quiet = quiets[version] = ["--quiet"] if "--quiet" in help_text else []
        out = work / version
        out.mkdir()
        plans[version] = {
            "python -c pass": [sys.executable, "-c", "pass"],
            "tdmp --help": tdmp + ["--help"],
            "tdmp fit --method kr": tdmp + ["fit", problem, "--method", "kr", *quiet, "--out",
                                            str(out / "kr.npz")],
            "tdmp fit --method lwr": tdmp + ["fit", problem, "--method", "lwr", *quiet,
                                             "--out", str(out / "lwr.npz")],
            "first rollout": [sys.executable, "-c", FIRST_ROLLOUT],
        }
    results = {version: {"samples": {}, "reported": [], "heavy": {}} for version in versions}
    for _ in range(repeats):
        for version, env in versions.items():
            samples = results[version]["samples"]
            for name, argv in plans[version].items():
                seconds, result = run(argv, env, work)
                samples.setdefault(name, []).append(seconds)
                if name == "first rollout":
                    imported, call = (float(v) for v in result.stdout.split())
                    samples.setdefault("first rollout: import tdmp", []).append(imported)
                    samples.setdefault("first rollout: the call", []).append(call)
                if name == "tdmp fit --method kr":
                    results[version]["reported"].append(result.stdout.strip())
    for version, env in versions.items():
        for method in ("kr", "lwr"):
            argv = [sys.executable, "-c", IMPORTED.format(heavy=HEAVY), "fit", problem,
                    "--method", method, *quiets[version], "--out",
                    str(work / version / f"{method}-heavy.npz")]
            result = run(argv, env, work)[1]
            results[version]["heavy"][method] = result.stderr.split("HEAVY", 1)[1].strip()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--problem", default="irregular", help="a shipped scenario name")
    parser.add_argument("--before", help="a checkout of another tdmp to measure too")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()

    from tdmp.problem.scenarios import scenario_path

    problem = str(scenario_path(args.problem))
    versions = {"now": dict(os.environ)}
    if args.before:
        versions["before"] = dict(os.environ) | {"PYTHONPATH": str(Path(args.before).resolve())}
    work = Path(tempfile.mkdtemp(prefix="tdmp-cold-"))
    try:
        results = measure(versions, problem, args.repeats, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    medians = {version: {name: float(np.median(values))
                         for name, values in result["samples"].items()}
               for version, result in results.items()}
    print(f"median of {args.repeats} fresh processes each ({args.problem})")
    print("| what | " + " | ".join(f"{v} | {v} minus `tdmp --help`" for v in versions) + " |")
    print("|---|" + "---|---|" * len(versions))
    for name in medians["now"]:
        cells = []
        for version in versions:
            seconds = medians[version][name]
            inside = name.startswith("first rollout:")
            extra = "" if inside or name in ("python -c pass", "tdmp --help") else \
                f"{(seconds - medians[version]['tdmp --help']) * 1e3:+.0f} ms"
            cells += [f"{seconds * 1e3:.0f} ms", extra]
        label = f"{name} (inside the process)" if name.startswith("first rollout:") else name
        print(f"| {label} | " + " | ".join(cells) + " |")
    for version, result in results.items():
        print(f"{version}: heavy modules imported: kr: {result['heavy']['kr']}; lwr: "
              f"{result['heavy']['lwr']}")
        print(f"{version}: tdmp fit --method kr says: {result['reported'][-1]}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"medians_s": medians, "results": results}, handle, indent=2)


if __name__ == "__main__":
    main()
