"""Run the benchmark suite and regenerate docs/benchmarks.md's tables: the one command.

Each module ``benchmarks/test_NAME.py`` runs in a process of its own (pytest with
pytest-benchmark); when it has finished, its results replace ``benchmarks/results/NAME.json``
and, after the last module, the page's tables are remade from the stored results
(:mod:`tables`). An interrupted run keeps the modules it finished; ``--resume`` skips the
modules whose stored results are from the current commit. A module whose benchmarks fail
keeps its old results and makes the run exit with 1; one whose benchmarks are all skipped (an
optional dependency missing) says why.

Usage::

    python benchmarks/run.py [NAME ...] [--resume] [--list] [--no-tables] [--results DIR]

Install the runner with ``pip install -e ".[dev]"`` (pytest-benchmark).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import tables  # noqa: E402  (the sibling module, from this folder)


def modules() -> list[str]:
    """The suite's module names, in the order they run."""
    return sorted(path.stem.removeprefix("test_") for path in HERE.glob("test_*.py"))


def current_commit() -> str | None:
    """HEAD of the checkout the suite is in, or None outside a clean git checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=HERE, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "tdmp"], cwd=HERE,
                               check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return None if dirty else head


def stored_commit(name: str, folder: Path) -> str | None:
    """The commit module ``name``'s stored results were measured at (None if changed)."""
    path = folder / f"{name}.json"
    if not path.is_file():
        return None
    info = json.loads(path.read_text()).get("commit_info", {})
    return None if info.get("dirty") else info.get("id")


def run_module(name: str, folder: Path) -> str:
    """Run one module into ``folder``; "done", "skipped" or "failed" (the old results kept
    unless "done")."""
    with tempfile.TemporaryDirectory() as scratch:
        output = Path(scratch) / "results.json"
        command = [sys.executable, "-m", "pytest", str(HERE / f"test_{name}.py"),
                   "--benchmark-only", f"--benchmark-json={output}", "-p", "no:cacheprovider",
                   "-p", "no:xdist",   # timings of one process at a time, never parallel
                   "-q", "-rs", "--benchmark-columns=median,rounds",
                   f"--rootdir={HERE}", "-c", str(HERE / "pytest.ini")]
        # run from inside an xdist worker (a test of this script), the child would think
        # itself one and switch its benchmarks off
        environment = {key: value for key, value in os.environ.items()
                       if not key.startswith("PYTEST_XDIST")}
        finished = subprocess.run(command, cwd=HERE, env=environment).returncode
        if finished not in (0, 5) or not output.is_file():
            return "failed"
        results = json.loads(output.read_text())
    if not results["benchmarks"]:
        return "skipped"
    tables.write_atomically(folder / f"{name}.json", json.dumps(results, indent=1))
    return "done"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="modules to run (default: all; see --list)")
    parser.add_argument("--resume", action="store_true",
                        help="skip modules whose stored results are from the current commit")
    parser.add_argument("--list", action="store_true", help="name the modules and stop")
    parser.add_argument("--no-tables", action="store_true",
                        help="do not rewrite docs/benchmarks.md afterwards")
    parser.add_argument("--results", type=Path, default=tables.RESULTS,
                        help="where to store the results (default: benchmarks/results; "
                             "another folder leaves the page alone)")
    args = parser.parse_args(argv)
    available = modules()
    if args.list:
        print("\n".join(available))
        return 0
    unknown = [name for name in args.names if name not in available]
    if unknown:
        print(f"benchmarks: error: no module {', '.join(unknown)}; expected some of "
              f"{', '.join(available)}", file=sys.stderr)
        return 2
    try:
        import pytest_benchmark  # noqa: F401
    except ImportError:
        print('benchmarks: error: the suite needs pytest-benchmark: pip install -e ".[dev]"',
              file=sys.stderr)
        return 2
    args.results.mkdir(parents=True, exist_ok=True)
    commit = current_commit()
    outcomes = {}
    for name in args.names or available:
        if args.resume and commit is not None and stored_commit(name, args.results) == commit:
            outcomes[name] = "kept (this commit's)"
            continue
        started = time.perf_counter()
        print(f"== {name}", flush=True)
        outcomes[name] = run_module(name, args.results)
        print(f"== {name}: {outcomes[name]} in {time.perf_counter() - started:.0f} s",
              flush=True)
    print("; ".join(f"{name} {outcome}" for name, outcome in outcomes.items()))
    if not args.no_tables and args.results.resolve() == tables.RESULTS:
        try:
            changed = tables.update_page()
        except tables.TableError as exc:
            print(f"benchmarks: error: {exc}", file=sys.stderr)
            return 2
        print(f"{tables.PAGE}: {'tables rewritten' if changed else 'tables up to date'}")
    return 1 if "failed" in outcomes.values() else 0


if __name__ == "__main__":
    sys.exit(main())
