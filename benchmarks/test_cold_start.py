"""What a fresh process pays before its first answer: each row a new process, run from an
empty directory (so that a checkout's ``tdmp/`` cannot shadow the installed package).

The interpreter alone is the baseline; ``tdmp --help`` (the parser, numpy); ``tdmp fit`` with
KR and LWR on the shipped ``irregular`` problem (load the problem file, imitate, fit, write
the model); ``import tdmp`` and one first ``DMP.rollout`` of 1000 samples. The figures name
the heavy modules a fit imported.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import describe

ROUNDS = 7
BASELINE = "python -c pass"
HEAVY = ("casadi", "osqp", "cvxpy", "pinocchio", "scipy.signal", "scipy.optimize",
         "scipy.linalg", "matplotlib")
FIRST_ROLLOUT = ("import numpy as np, tdmp; tdmp.DMP(n_basis=25).rollout(np.zeros((2, 25)), "
                 "np.zeros(2), np.ones(2), np.linspace(0.0, 1.0, 1000))")
IMPORTED = ("import sys; from tdmp.app.cli import main; main(sys.argv[1:]); "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules) or 'none', "
            "file=sys.stderr)")


def tdmp_command() -> list[str]:
    """How users start tdmp: the installed script beside this interpreter, else -m."""
    script = Path(sys.executable).with_name("tdmp")
    return [str(script)] if script.exists() else [sys.executable, "-m", "tdmp"]


def run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run(argv, capture_output=True, text=True, cwd=cwd)
    if result.returncode != 0:
        raise AssertionError(f"{' '.join(argv)} failed: {result.stderr.strip()}")
    return result


def _fit(method: str, out: Path) -> list[str]:
    return tdmp_command() + ["fit", "irregular", "--method", method, "--quiet", "--out",
                             str(out / f"{method}.npz")]


CASES = {BASELINE: lambda out: [sys.executable, "-c", "pass"],
         "tdmp --help": lambda out: tdmp_command() + ["--help"],
         "tdmp fit --method kr": lambda out: _fit("kr", out),
         "tdmp fit --method lwr": lambda out: _fit("lwr", out),
         "import tdmp and a first rollout": lambda out: [sys.executable, "-c", FIRST_ROLLOUT]}


@pytest.mark.parametrize("case", list(CASES))
def test_fresh_process(benchmark, case, tmp_path):
    argv = CASES[case](tmp_path)
    heavy = None
    if case.startswith("tdmp fit"):
        method = case.rsplit(" ", 1)[1]
        heavy = run([sys.executable, "-c", IMPORTED, *_fit(method, tmp_path)[len(
            tdmp_command()):]], tmp_path).stderr.strip().splitlines()[-1]
    describe(benchmark, case, baseline=BASELINE, **{"heavy modules imported": heavy})
    benchmark.pedantic(run, (argv, tmp_path), rounds=ROUNDS, warmup_rounds=1)
