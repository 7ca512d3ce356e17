"""The benchmark suite's tables (benchmarks/tables.py): made from stored results, never
pasted, and the published page in step with them."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"tdmp_benchmarks_{name}", SUITE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


tables = _load("tables")


def _row(case, median, rounds=1, baseline=None, order=0, **columns):
    return {"stats": {"median": median, "rounds": rounds},
            "extra_info": {"case": case, "order": order, "baseline": baseline,
                           "columns": columns}}


def _results(*rows):
    return {"name": "demo", "benchmarks": list(rows), "datetime": "2026-12-25T10:00:00",
            "machine_info": {"cpu": {"brand_raw": "Test CPU", "count": 2},
                             "python_version": "3.11.7"},
            "commit_info": {"id": "0123456789abcdef", "dirty": False},
            "versions": {"numpy": "2.4"}}


def test_ratios_are_medians_divided_in_the_same_run_and_rows_keep_their_order():
    text = tables.results_table(_results(
        _row("tdmp", 0.003, rounds=21, baseline="numpy", order=2, M=25),
        _row("numpy", 0.0005, rounds=21, order=1, M=25)))
    lines = text.splitlines()
    assert lines[0] == "| case | median time | ratio | M |"
    assert lines[2] == "| numpy | 500 µs (21 rounds) | 1 (baseline) | 25 |"
    assert lines[3] == "| tdmp | 3 ms (21 rounds) | 6x | 25 |"     # 0.003 / 0.0005


def test_figures_most_rows_lack_share_one_column_named_in_their_cells():
    text = tables.results_table(_results(
        _row("fit", 12.5, order=0, verified=True, clearance=0.20512),
        _row("check", 2.0, order=1, verified=False, spheres=20),
        _row("mesh", 0.0042, order=2, verified=None, geometries=17)))
    lines = text.splitlines()
    assert lines[0] == "| case | median time | verified | figures |"
    assert lines[2] == "| fit | 12.5 s | yes | clearance 0.2051 |"
    assert lines[3] == "| check | 2 s | no | spheres 20 |"
    assert lines[4] == "| mesh | 4.2 ms | — | geometries 17 |"


def test_a_baseline_that_is_not_a_row_is_refused_in_one_line():
    with pytest.raises(tables.TableError, match="compared with 'absent'"):
        tables.results_table(_results(_row("a", 1.0, baseline="absent")))


def test_the_page_is_rewritten_between_its_markers_only(tmp_path):
    results, modules = tmp_path / "results", tmp_path / "suite"
    results.mkdir()
    modules.mkdir()
    (results / "demo.json").write_text(json.dumps(_results(_row("a", 2.0))))
    (modules / "test_demo.py").write_text('"""What demo measures."""\n')
    page = tmp_path / "page.md"
    page.write_text("# Title\n\nprose\n\n<!-- benchmark: demo -->\nold table\n"
                    "<!-- /benchmark -->\n\nafter\n")
    assert tables.update_page(page, results, check=True, modules=modules)
    assert "old table" in page.read_text()                   # check leaves it alone
    assert tables.update_page(page, results, modules=modules)
    text = page.read_text()
    assert text.startswith("# Title\n\nprose\n\n<!-- benchmark: demo -->\nWhat demo measures.")
    assert "at commit 0123456 on Test CPU (2 cores), Python 3.11.7, numpy 2.4" in text
    assert "| a | 2 s |" in text and "old table" not in text and text.endswith("after\n")
    assert not tables.update_page(page, results, modules=modules)     # now in step
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize(("content", "message"), [
    (None, "no results yet; run `python benchmarks/run.py demo`"),
    ("{not json", "not a results file of the suite"),
    (json.dumps({"benchmarks": [{"stats": {}}]}), "not a results file of the suite")])
def test_missing_or_broken_results_are_refused_in_one_line(tmp_path, content, message):
    if content is not None:
        (tmp_path / "demo.json").write_text(content)
    with pytest.raises(tables.TableError, match=message) as caught:
        tables.load_results("demo", tmp_path)
    assert "\n" not in str(caught.value)


def test_the_published_page_is_generated_from_the_stored_results():
    assert not tables.update_page(check=True), \
        "docs/benchmarks.md differs from benchmarks/results: run python benchmarks/tables.py"


def test_every_module_of_the_suite_is_published_and_has_results():
    page = tables.PAGE.read_text()
    published = {match.group(2) for match in tables.MARKED.finditer(page)}
    modules = {path.stem.removeprefix("test_") for path in SUITE.glob("test_*.py")}
    assert published == modules
    assert {path.stem for path in tables.RESULTS.glob("*.json")} == modules


def test_the_suite_collects(tmp_path):
    pytest.importorskip("pytest_benchmark")
    import subprocess

    result = subprocess.run([sys.executable, "-m", "pytest", str(SUITE), "--collect-only", "-q",
                             "-p", "no:cacheprovider", f"--rootdir={SUITE}", "-c",
                             str(SUITE / "pytest.ini")], capture_output=True, text=True,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "error" not in result.stdout.lower()


def test_one_command_runs_a_module_into_its_results_and_leaves_the_page_alone(tmp_path):
    """``benchmarks/run.py NAME --results DIR``: the module's benchmarks run in their own
    process, and their results land in DIR/NAME.json, ready for the tables; the published
    page is only rewritten from benchmarks/results itself."""
    pytest.importorskip("pytest_benchmark")
    import subprocess

    page = tables.PAGE.read_text()
    result = subprocess.run([sys.executable, str(SUITE / "run.py"), "rollout", "--results",
                             str(tmp_path)], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "rollout done" in result.stdout
    stored = json.loads((tmp_path / "rollout.json").read_text())
    assert stored["benchmarks"] and all(row["stats"]["median"] > 0
                                        for row in stored["benchmarks"])
    assert "| case | median time |" in tables.results_table(stored)
    assert tables.PAGE.read_text() == page
    bad = subprocess.run([sys.executable, str(SUITE / "run.py"), "no_such_module"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "no module no_such_module" in bad.stderr
