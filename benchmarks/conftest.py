"""Shared fixtures of the benchmark suite (``python benchmarks/run.py``).

Every benchmark is a pytest test that times one thing with pytest-benchmark's ``benchmark``
fixture and describes its table row with :func:`describe`: the case's name, the row it is
compared with (a ratio measured in the same run) and the figures beside the time. The suite
is not part of the test run (``testpaths`` is ``tests``); :mod:`run` runs it module by module
and :mod:`tables` turns the stored results into docs/benchmarks.md's tables.
"""

from __future__ import annotations

import functools
import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest

import tdmp

_ROW_ORDER = itertools.count()


def describe(benchmark, case: str, *, baseline: str | None = None, **columns) -> None:
    """Name the table row of ``benchmark`` and the figures it shows beside the time.

    Parameters
    ----------
    benchmark : pytest_benchmark.fixture.BenchmarkFixture
    case : str
        The row's first cell: what was timed.
    baseline : str, optional
        The ``case`` of a row of the same module to divide this row's median time by.
    **columns
        Further cells, in order (JSON values: numbers, strings, booleans, None).
    """
    benchmark.group = Path(benchmark.fullname.split("::")[0]).stem.removeprefix("test_")
    benchmark.extra_info.update({"case": case, "order": next(_ROW_ORDER), "baseline": baseline,
                                 "columns": dict(columns)})


def once(benchmark, function):
    """Time one call of ``function`` (a fit of seconds is not repeated); its result."""
    return benchmark.pedantic(function, rounds=1, iterations=1, warmup_rounds=0)


@functools.cache
def scenario(name: str) -> tdmp.Problem:
    """A shipped scenario's problem, loaded once per process."""
    return tdmp.load_problem(tdmp.scenarios.scenario_path(name))


def held_out_queries(problem, count: int, seed: int = 12345) -> np.ndarray:
    """``count`` queries drawn uniformly in the inner 80 % of the query box (seeded)."""
    bounds = np.asarray(problem.task.query_bounds, dtype=float)
    low, high = bounds[:, 0], bounds[:, 1]
    margin = 0.1 * (high - low)
    return np.random.default_rng(seed).uniform(low + margin, high - margin,
                                               size=(count, len(low)))


@pytest.fixture(autouse=True)
def _quiet_warnings():
    """Fits on hard problems warn (a ClearanceWarning, say); the tables report the figures."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def pytest_benchmark_update_json(config, benchmarks, output_json):
    """Store the versions the figures depend on beside pytest-benchmark's machine info."""
    import casadi
    import osqp
    import scipy

    output_json["versions"] = {"tdmp": tdmp.__version__, "numpy": np.__version__,
                               "scipy": scipy.__version__, "casadi": casadi.__version__,
                               "osqp": getattr(osqp, "__version__", "?")}
