"""docs/benchmarks.md's tables, made from the suite's stored results.

The page marks each generated table with a pair of comment lines::

    <!-- benchmark: rollout -->
    ... (replaced) ...
    <!-- /benchmark -->

and :func:`update_page` replaces what stands between them by what ``benchmarks/test_rollout.py``
measures (its docstring), a line saying where and when it was measured and the table of
``benchmarks/results/rollout.json`` (written by ``python benchmarks/run.py``). Nothing here
times anything or imports tdmp.

Usage::

    python benchmarks/tables.py [--check]     # rewrite the page (or only compare it)
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
PAGE = HERE.parent / "docs" / "benchmarks.md"
MARKED = re.compile(r"(<!-- benchmark: ([\w-]+) -->\n)(.*?)(<!-- /benchmark -->)", re.S)


class TableError(Exception):
    """A results file or the page that cannot be turned into tables (one line)."""


def format_seconds(seconds: float) -> str:
    """A duration with a unit that keeps three or four significant digits."""
    if seconds >= 1.0:
        return f"{seconds:.3g} s" if seconds < 100 else f"{seconds:.0f} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds * 1e6:.3g} µs"


def format_cell(value) -> str:
    """One cell: booleans as yes/no, floats to four significant digits, None as a dash."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def results_table(results: dict) -> str:
    """The markdown table of one results file (pytest-benchmark's JSON, one module's rows).

    Rows in the order the benchmarks ran; the columns: the case, the median time (and the
    rounds it is the median of), the ratio to the row named as its baseline where there is
    one, then every figure at least half the rows describe, in order of first appearance,
    and last the other figures, named in their cells.
    """
    rows = sorted(results["benchmarks"], key=lambda row: row["extra_info"]["order"])
    medians = {row["extra_info"]["case"]: row["stats"]["median"] for row in rows}
    figures: list[str] = []
    for row in rows:
        figures += [key for key in row["extra_info"]["columns"] if key not in figures]
    # A figure most rows lack would leave its column mostly empty: such figures share one
    # last column, each named in its cell.
    counts = {key: sum(key in row["extra_info"]["columns"] for row in rows) for key in figures}
    scattered = [key for key in figures if 2 * counts[key] < len(rows)]
    figures = [key for key in figures if key not in scattered]
    baselines = {row["extra_info"].get("baseline") for row in rows} - {None}
    ratios = bool(baselines)
    header = (["case", "median time"] + (["ratio"] if ratios else []) + figures
              + (["figures"] if scattered else []))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        info, stats = row["extra_info"], row["stats"]
        rounds = stats["rounds"]
        cells = [format_cell(info["case"]),
                 format_seconds(stats["median"]) + (f" ({rounds} rounds)" if rounds > 1 else "")]
        if ratios:
            baseline = info.get("baseline")
            if baseline is None or baseline == info["case"]:
                cells.append("1 (baseline)" if info["case"] in baselines else "")
            elif baseline not in medians:
                raise TableError(f"{results['name']}: row {info['case']!r} is compared with "
                                 f"{baseline!r}, which is not among its rows")
            else:
                ratio = f"{stats['median'] / medians[baseline]:.3g}x"
                cells.append(ratio if len(baselines) == 1 else f"{ratio} {baseline}")
        cells += [format_cell(info["columns"].get(key)) for key in figures]
        if scattered:
            cells.append("; ".join(f"{format_cell(key)} {format_cell(info['columns'][key])}"
                                   for key in scattered if key in info["columns"]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def provenance(results: dict) -> str:
    """Where and when one results file was measured, and the command that remakes it."""
    machine, commit = results["machine_info"], results.get("commit_info", {})
    cpu = machine.get("cpu", {})
    cpu_name = cpu.get("brand_raw") or machine.get("processor") or "unknown CPU"
    cores = cpu.get("count")
    revision = str(commit.get("id", "unknown"))[:7] + (" (with changes)" if commit.get("dirty")
                                                      else "")
    versions = ", ".join(f"{name} {version}" for name, version in
                         results.get("versions", {}).items())
    return (f"Measured {results['datetime'][:10]} at commit {revision} on {cpu_name}"
            f"{f' ({cores} cores)' if cores else ''}, Python {machine.get('python_version')}"
            f"{f', {versions}' if versions else ''}: "
            f"`python benchmarks/run.py {results['name']}`.")


def load_results(name: str, folder: Path = RESULTS) -> dict:
    """The stored results of benchmark module ``name``, checked for what the table reads."""
    path = folder / f"{name}.json"
    if not path.is_file():
        raise TableError(f"{path}: no results yet; run `python benchmarks/run.py {name}`")
    try:
        results = json.loads(path.read_text())
        for row in results["benchmarks"]:
            row["stats"]["median"], row["extra_info"]["case"], row["extra_info"]["order"]
    except (ValueError, KeyError, TypeError) as exc:
        raise TableError(f"{path}: not a results file of the suite ({exc!r})") from None
    results["name"] = name
    return results


def description(name: str, modules: Path = HERE) -> str:
    """What benchmark module ``name`` measures: its docstring (read, not imported)."""
    path = modules / f"test_{name}.py"
    if not path.is_file():
        raise TableError(f"the page names benchmark {name!r}, but there is no {path}")
    text = ast.get_docstring(ast.parse(path.read_text()))
    if not text:
        raise TableError(f"{path}: no module docstring to say what it measures")
    return text


def render_page(text: str, folder: Path = RESULTS, modules: Path = HERE) -> str:
    """``text`` with every marked block replaced by its module's description, where and when
    its results were measured, and their table."""
    def block(match: re.Match) -> str:
        name = match.group(2)
        results = load_results(name, folder)
        return (f"{match.group(1)}{description(name, modules)}\n\n{provenance(results)}\n\n"
                f"{results_table(results)}\n{match.group(4)}")

    return MARKED.sub(block, text)


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file: never half a file."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def update_page(page: Path = PAGE, folder: Path = RESULTS, *, check: bool = False,
                modules: Path = HERE) -> bool:
    """Rewrite ``page``'s marked blocks from ``folder``'s results; whether it changed.

    With ``check``, only compare: the page is left as it is.
    """
    text = page.read_text()
    rendered = render_page(text, folder, modules)
    if rendered != text and not check:
        write_atomically(page, rendered)
    return rendered != text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the page's tables differ from the stored results")
    args = parser.parse_args(argv)
    try:
        changed = update_page(check=args.check)
    except TableError as exc:
        print(f"benchmarks: error: {exc}", file=sys.stderr)
        return 2
    if args.check and changed:
        print(f"{PAGE}: its tables differ from benchmarks/results; run "
              f"`python benchmarks/tables.py`", file=sys.stderr)
        return 1
    print(f"{PAGE}: {'rewritten' if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
