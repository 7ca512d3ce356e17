"""``tdmp sweep SWEEP.toml``: problems x methods x hyperparameters x seeds, resumable.

A sweep file::

    [sweep]
    problems = ["singular_obstacle", "problems/my_problem.py"]   # scenario names or files
    methods = ["kr", "lwr", "switching"]
    seeds = [0, 1]                   # optional, default [0]; only methods that sample
                                     # (switching) run once per seed, the others once
    grid = 101                       # optional: test queries per query dimension

    [params.lwr]                     # optional, per method: lists are swept, scalars fixed
    n_kernels = [3, 5]

    [params.task]                    # a setting whose value is a list: a list of lists
    steps = [["feasibility", "free"], ["sides", "feasibility", "free", "restart"]]

Every task fits one estimator on one problem and measures its movements over a grid of test
queries across ``query_bounds``: collisions, queries below the clearance, the minimum
clearance, and the fit time. Each finished task is appended to ``OUT/results.jsonl`` as one
JSON line, written with a single ``write`` and flushed to disk, so an interrupted sweep (Ctrl-C
or a kill) keeps what it finished; a rerun skips the tasks already there (a torn last line from
a kill is discarded) and runs the rest, so that every task's result ends up there exactly
once. Tasks run in local processes (``--workers N``) or on a Dask distributed cluster
(``--scheduler ADDRESS``); results do not depend on where a task ran.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..util.io import ensure_directory
from ..util.progress import Progress
from ..util.validation import TdmpError, check_memory, exception_line

__all__ = ["SweepTask", "load_sweep", "read_results", "run_sweep", "run_task"]


@dataclass(frozen=True)
class SweepTask:
    """One fit: a problem (scenario name or absolute file path), a method, its settings and a
    seed."""

    problem: str
    method: str
    params: tuple          # sorted (name, value) pairs, JSON-serialisable values
    seed: int
    grid: int

    @property
    def key(self) -> str:
        text = json.dumps([self.problem, self.method, list(self.params), self.seed, self.grid])
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def describe(self) -> dict:
        return {"problem": self.problem, "method": self.method, "params": dict(self.params),
                "seed": self.seed, "grid": self.grid}


def _toml(path: Path) -> dict:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise TdmpError(f"{path}: no such sweep file") from None
    except IsADirectoryError:
        raise TdmpError(f"{path}: is a directory, expected a sweep file (.toml)") from None
    except OSError as exc:
        raise TdmpError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise TdmpError(f"{path}: not a valid TOML file ({exception_line(exc)})") from None


def _problem_path(entry: str, base: Path) -> str:
    """A scenario name as it is (so task keys do not depend on where tdmp is installed), or
    the problem file's absolute path."""
    from ..problem.scenarios import SCENARIOS

    if entry in SCENARIOS:
        return entry
    path = (base / entry) if not Path(entry).is_absolute() else Path(entry)
    if not path.is_file():
        raise TdmpError(f"problem {entry!r}: neither a scenario ({', '.join(SCENARIOS)}) nor a "
                        f"file")
    return str(path.resolve())


def load_sweep(path) -> list[SweepTask]:
    """The tasks of a sweep file, validated (methods and settings) before anything runs."""
    from ..models import make_estimator, method_names

    path = Path(path)
    data = _toml(path)
    unknown = sorted(set(data) - {"sweep", "params"})
    if unknown:
        raise TdmpError(f"{path}: unknown table(s) {unknown}; expected [sweep] and [params.*]")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise TdmpError(f"{path}: missing the [sweep] table")
    extra = sorted(set(sweep) - {"problems", "methods", "seeds", "grid"})
    if extra:
        raise TdmpError(f"{path}: [sweep] has unknown key(s) {extra}; expected problems, "
                        f"methods, seeds, grid")
    problems, methods = sweep.get("problems"), sweep.get("methods")
    for name, value in (("problems", problems), ("methods", methods)):
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise TdmpError(f"{path}: [sweep] {name} must be a non-empty list of strings")
    seeds = sweep.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                       for s in seeds)):
        raise TdmpError(f"{path}: [sweep] seeds must be a non-empty list of integers >= 0")
    grid = sweep.get("grid", 101)
    if not isinstance(grid, int) or isinstance(grid, bool) or grid < 2:
        raise TdmpError(f"{path}: [sweep] grid must be an integer >= 2, got {grid!r}")
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise TdmpError(f"{path}: params must be tables [params.METHOD], got "
                        f"{type(params).__name__}")
    for method, table in params.items():
        if method not in methods:
            raise TdmpError(f"{path}: [params.{method}] but {method!r} is not in methods")
        if not isinstance(table, dict):
            raise TdmpError(f"{path}: params.{method} must be a table [params.{method}], got "
                            f"{type(table).__name__}")
        for name, value in table.items():
            if isinstance(value, list) and not value:
                raise TdmpError(f"{path}: [params.{method}] {name} is an empty list (no "
                                f"value to sweep)")
    resolved = [_problem_path(p, path.parent) for p in problems]
    for entry in resolved:
        _check_grid_size(entry, grid, path)
    tasks = []
    for method in methods:
        if method not in method_names():
            raise TdmpError(f"{path}: unknown method {method!r}; known: "
                            f"{', '.join(method_names())}")
        table = params.get(method, {})
        if "random_state" in table:
            raise TdmpError(f"{path}: [params.{method}] random_state: the sweep's seeds set it "
                            f"(seeds = [...])")
        names = sorted(table)
        choices = [table[n] if isinstance(table[n], list) else [table[n]] for n in names]
        for combination in itertools.product(*choices):
            settings = dict(zip(names, combination))
            try:
                make_estimator(method, **settings)
            except TdmpError as exc:
                raise TdmpError(f"{path}: [params.{method}]: {exc}") from None
            # Seeds multiply only the methods that sample (their constructor takes a
            # random_state):
            # a deterministic method would write the same result once per seed.
            method_seeds = seeds if _samples(method) else seeds[:1]
            for problem, seed in itertools.product(resolved, method_seeds):
                tasks.append(SweepTask(problem, method, tuple(sorted(settings.items())),
                                       int(seed), int(grid)))
    if not tasks:
        raise TdmpError(f"{path}: the sweep has no tasks")
    # A method, problem or seed named twice is one task, run once.
    unique = {}
    for task in tasks:
        unique.setdefault(task.key, task)
    return list(unique.values())


def _samples(method: str) -> bool:
    """Whether the generaliser ``method`` draws random numbers (takes a ``random_state``)."""
    import inspect

    from ..models import GENERALISERS

    return "random_state" in inspect.signature(GENERALISERS[method]).parameters


def _check_grid_size(entry: str, grid: int, path: Path) -> None:
    """Refuse a grid whose movements would not fit in memory, before any task runs."""
    from ..problem.files import load_problem
    from ..problem.scenarios import SCENARIOS, scenario_path

    problem = load_problem(scenario_path(entry) if entry in SCENARIOS else entry)
    k = problem.task.query_dim
    try:
        check_memory(float(grid) ** k * problem.times.size * problem.demos.dim * 8 * 6,
                     f"grid = {grid} on {entry} ({k}-D queries, {float(grid) ** k:.3g} "
                     f"movements)")
    except TdmpError as exc:
        raise TdmpError(f"{path}: [sweep] {exc}") from None


def run_task(task: SweepTask) -> dict:
    """Fit and evaluate one task; failures are results too (status "error")."""
    from ..models import make_estimator
    from ..problem.files import load_problem
    from ..util.grid import query_grid

    record = {"key": task.key} | task.describe()
    started = time.perf_counter()
    from ..problem.scenarios import SCENARIOS, scenario_path

    try:
        path = scenario_path(task.problem) if task.problem in SCENARIOS else task.problem
        problem = load_problem(path)
        model = make_estimator(task.method, random_state=task.seed, **dict(task.params))
        model.fit(problem)
        fit_seconds = time.perf_counter() - started
        grid = query_grid(problem.task.query_bounds, task.grid)
        clearance = model.generate(grid).min_clearance
        finite = clearance[np.isfinite(clearance)]
        record |= {"status": "ok", "grid_queries": len(grid),
                   "collisions": int(np.sum(clearance < 0)),
                   "below_clearance": int(np.sum(clearance < problem.task.clearance)),
                   "min_clearance": float(finite.min()) if finite.size else None,
                   "fit_seconds": fit_seconds, "summary": model.summary()}
    except TdmpError as exc:
        record |= {"status": "error", "error": str(exc),
                   "fit_seconds": time.perf_counter() - started}
    except (Exception, SystemExit, KeyboardInterrupt) as exc:  # a task's failure is its result
        record |= {"status": "error", "error": exception_line(exc),
                   "fit_seconds": time.perf_counter() - started}
    return record


def read_results(path) -> list[dict]:
    """The complete lines of a results file (a torn last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    if not path.is_file():
        raise TdmpError(f"{path}: is not a file (a sweep's results are written there)")
    try:
        lines = path.read_text(encoding="utf-8").split("\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise TdmpError(f"{path}: cannot read ({exception_line(exc)})") from None
    # A kill can tear only the last line (no newline after it): that task runs again. Any
    # other line that is not a result is an error, not something to drop silently.
    *complete, last = lines
    records = []
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            record = None
        if not isinstance(record, dict) or not isinstance(record.get("key"), str):
            raise TdmpError(f"{path}:{number}: not a tdmp sweep result; move the file away or "
                            f"give another --out")
        records.append(record)
    return records


def _repair(path: Path, records: list[dict]) -> None:
    """Rewrite the results file without a torn tail (atomically)."""
    from ..util.io import atomic_write

    text = "".join(json.dumps(r) + "\n" for r in records)
    atomic_write(path, lambda handle: handle.write(text.encode()))


def _append(fd: int, record: dict) -> None:
    os.write(fd, (json.dumps(record) + "\n").encode())
    os.fsync(fd)


def run_sweep(tasks: list[SweepTask], out, *, workers: int = 1, scheduler: str | None = None,
              progress: bool = True) -> list[dict]:
    """Run the tasks not yet in ``out/results.jsonl``; returns every result.

    Raises
    ------
    KeyboardInterrupt
        After writing what finished (a rerun resumes).
    """
    client = _connect(scheduler) if scheduler is not None and tasks else None
    try:
        return _run(tasks, out, workers, client, progress)
    finally:
        if client is not None:
            client.close()


def _run(tasks, out, workers, client, progress) -> list[dict]:
    out = ensure_directory(out)
    results_path = out / "results.jsonl"
    done = read_results(results_path)
    raw = results_path.read_bytes() if results_path.exists() else b""
    if raw and not raw.endswith(b"\n"):   # a line torn by a kill: rewrite without it
        _repair(results_path, done)
    finished = {r["key"] for r in done}
    todo = [t for t in tasks if t.key not in finished]
    # a bar on a terminal, a line every few seconds in a log (tdmp.util.progress)
    counter = Progress(progress, "sweep").counter(len(tasks), "tasks done", "task",
                                                  initial=len(tasks) - len(todo))
    fd = os.open(results_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        for record in _execute(todo, workers, client):
            _append(fd, record)
            counter.update(note=f"{record.get('method')} on {Path(record.get('problem', '')).stem}")
    finally:
        os.close(fd)
        counter.close()
    return read_results(results_path)


def _connect(scheduler: str):
    """A Dask client of the scheduler at ``scheduler`` (before any output is written)."""
    try:
        from distributed import Client
    except ImportError:
        raise TdmpError("--scheduler needs Dask's distributed package: pip install "
                        "'tdmp[dask]'") from None
    try:
        return Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise TdmpError(f"--scheduler {scheduler}: cannot connect ({exception_line(exc)})"
                        ) from None
    except Exception as exc:  # distributed parses addresses in many ways
        raise TdmpError(f"--scheduler {scheduler}: not a scheduler address "
                        f"({exception_line(exc)})") from None


def _execute(tasks, workers: int, client):
    """Yield results as tasks finish, in local processes or on a Dask cluster."""
    if not tasks:
        return
    if client is not None:
        from distributed import as_completed

        futures = [client.submit(run_task, task, pure=False) for task in tasks]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            client.cancel(futures)
        return
    import multiprocessing

    # Tasks always run in worker processes, even with one worker: compiled solver code can
    # swallow a Ctrl-C, so the parent, which only waits, handles it and terminates the
    # workers, which ignore SIGINT themselves.
    # One BLAS/OpenMP thread per worker (as Dask's workers do): with as many processes as
    # cores, multi-threaded BLAS in each oversubscribes them and makes the pool slower than
    # one process.
    # Fresh ("spawn") processes read these variables when they import numpy.
    saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
    os.environ.update({name: "1" for name in _THREAD_VARIABLES})
    pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
    # A pool replaces a worker that dies (a problem function that ends its process) but
    # loses its task, and would wait for it forever: a new worker means one died.
    first_workers = {process.pid for process in pool._pool}
    try:
        results = pool.imap_unordered(run_task, tasks)
        while True:
            try:
                record = results.next(timeout=1.0)
            except StopIteration:
                break
            except multiprocessing.TimeoutError:
                if {process.pid for process in pool._pool} - first_workers:
                    raise TdmpError("a sweep worker process died while running a task (a "
                                    "problem function that ends its process, or the system "
                                    "killing it); finished tasks are kept, a rerun resumes"
                                    ) from None
                continue
            yield record
        pool.close()
    finally:
        pool.terminate()
        pool.join()
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
