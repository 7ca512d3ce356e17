"""The tutorial's code blocks run as written, in order, and what it claims holds."""

import re
from pathlib import Path

import numpy as np
import pytest

from tdmp.app.experiments.comparison import SCENARIOS as SCENARIO_NAMES

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_tutorial_runs(tmp_path, monkeypatch):
    text = (DOCS / "tutorial.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for block in blocks:
        exec(compile(block, "tutorial.md", "exec"), namespace)
    results = namespace["results"]
    # The tutorial's claims: KR comes below the clearance somewhere, the others do not.
    assert np.sum(results["kr"] < 0.1) > 0
    for method in ("lwr", "task", "switching"):
        assert results[method].min() >= 0.1
    assert (tmp_path / "my_problem.png").read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------- docs/ and tdmp experiment
def test_every_figure_is_referenced_and_every_table_has_its_experiment():
    """docs/img holds only figures a page shows, every page's image exists, and every
    regenerated table in docs/ belongs to a registered experiment with that page."""
    from tdmp.app.experiments import EXPERIMENTS

    pages = {page.name: page.read_text(encoding="utf-8") for page in DOCS.glob("*.md")}
    referenced = {name for text in pages.values()
                  for name in re.findall(r"\(img/([^)\s]+\.png)\)", text)}
    present = {path.name for path in (DOCS / "img").glob("*.png")}
    assert referenced == present, (f"shown but missing: {referenced - present}; present "
                                   f"but shown nowhere: {present - referenced}")
    for page, text in pages.items():
        for name in re.findall(r"<!-- table: tdmp experiment (\S+) \(", text):
            assert name in EXPERIMENTS and EXPERIMENTS[name].doc == page, (page, name)
    documented = {e.doc for e in EXPERIMENTS.values() if e.doc}
    for page in documented:
        assert "<!-- table: tdmp experiment" in pages[page], page


def table_rows(table: str) -> dict:
    """A markdown table of tdmp.app.reporting.markdown_table: (scenario, method) -> cells."""
    lines = table.strip().splitlines()
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = {}
    for line in lines[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        rows[cells[0], cells[1]] = dict(zip(header[2:], cells[2:]))
    return rows


def published_rows(experiment: str) -> dict:
    """The table ``tdmp experiment NAME --docs`` wrote into its page."""
    from tdmp.app.experiments import EXPERIMENTS, markers

    text = (DOCS / EXPERIMENTS[experiment].doc).read_text(encoding="utf-8")
    begin, end = markers(experiment)
    return table_rows(text.split(begin)[1].split(end)[0])


def rerun_rows(results: dict, columns, scenario_label, method_label) -> dict:
    """The same table's rows recomputed now."""
    from tdmp.app.reporting import markdown_table

    return table_rows(markdown_table(results, columns, scenario_label, method_label))


#: Columns that are not results of the method (wall time differs on every run).
UNPINNED = {"fit s"}


def cells_agree(published: str, now: str) -> bool:
    """Whether a recomputed cell reproduces the published one.

    Counts (collisions, models, outliers, grid queries) and text must be equal. A continuous
    value is printed rounded (3 decimals, or 3-4 significant digits), and it may lie within
    rounding of the last printed digit's boundary: on another CPU (other BLAS kernels, other
    rounding in every matrix product) it can print one unit apart in that digit and no more.
    So a number printed with a decimal point agrees when it is within one unit of its last
    printed digit; that is the reproducible precision of every continuous column.
    """
    if published == now:
        return True
    try:
        a, b = float(published), float(now)
    except ValueError:
        return False
    if "." not in published or "." not in now:     # counts
        return False
    mantissa = published.lower().split("e")[0]
    exponent = int(published.lower().split("e")[1]) if "e" in published.lower() else 0
    unit = 10.0 ** (exponent - len(mantissa.split(".")[1]))
    return abs(a - b) <= unit * (1 + 1e-9)


def assert_rows_match(experiment: str, rerun: dict) -> None:
    published = published_rows(experiment)
    assert rerun, "nothing recomputed"
    for key, cells in rerun.items():
        assert key in published, f"{experiment}: no published row {key}"
        for column, value in cells.items():
            if column in UNPINNED:
                continue
            assert cells_agree(published[key][column], value), (
                f"docs table of `tdmp experiment {experiment}` is stale at {key}, {column!r}: "
                f"published {published[key][column]}, now {value}; rebuild it with "
                f"`tdmp experiment {experiment} --docs docs`")


def test_cells_agree_to_their_last_printed_digit_and_counts_exactly():
    assert cells_agree("52", "52") and not cells_agree("52", "51")
    assert cells_agree("0.000149", "0.000148") and not cells_agree("0.000149", "0.000147")
    assert cells_agree("0.123", "0.124") and not cells_agree("0.123", "0.125")
    assert cells_agree("1.5e-05", "1.6e-05") and not cells_agree("1.5e-05", "1.7e-05")
    assert not cells_agree("0.123", "n/a") and cells_agree("2 (0.5)", "2 (0.5)")


def _scenario_rows(experiment: str, label: str) -> set:
    return {key for key in published_rows(experiment) if key[0] == label}


@pytest.mark.parametrize("name", list(SCENARIO_NAMES))
def test_published_comparison_and_task_rows_match_a_rerun(name):
    """Every row of docs/switching.md's comparison table and of docs/task.md's table (every
    method: KR, LWR, the task-oriented fit, switching and the paper's forms) recomputed on
    the published grids: a change that moves a published number fails here."""
    from tdmp.app.experiments import comparison, task

    label = f"{name} ({comparison.SCENARIOS[name][0]})"
    shown = ("kr", "lwr", "task", "switching")
    methods = shown + (tuple(m for m in task.METHODS if m not in shown)
                       if name in task.SCENARIOS else ())
    results = comparison.evaluate(name, methods)[4]

    def method_label(m):
        return comparison.METHODS[m][0]

    tables = [("comparison", comparison.COLUMNS, shown)]
    if name in task.SCENARIOS:
        tables.append(("task", task.COLUMNS, task.METHODS))
    for experiment, columns, table_methods in tables:
        rerun = rerun_rows({name: {m: results[m] for m in table_methods}}, columns,
                           lambda n: label, method_label)
        assert set(rerun) == _scenario_rows(experiment, label), (
            f"docs table of `tdmp experiment {experiment}`: other rows for {label} than a "
            f"rerun gives; rebuild it with `tdmp experiment {experiment} --docs docs`")
        assert_rows_match(experiment, rerun)


@pytest.mark.parametrize("name", ["arm_approach", "arm_circles"])
def test_published_paper_terms_rows_match_a_rerun(name):
    """Every row of docs/experiments.md's table of the arm experiments on the paper's terms."""
    from tdmp.app.experiments import comparison, paper_terms

    label = f"{name} ({comparison.SCENARIOS[name][0]})"
    results = comparison.evaluate(name, paper_terms.METHODS, paper_terms.paper_problem)[4]
    rerun = rerun_rows({name: results}, paper_terms.COLUMNS, lambda n: label,
                       lambda m: comparison.METHODS[m][0])
    assert set(rerun) == _scenario_rows("paper-terms", label)
    assert_rows_match("paper-terms", rerun)


def test_published_regression_table_matches_a_rerun():
    from tdmp.app.experiments import regression

    results = {name: regression.run_scenario(name)[3] for name in regression.SCENARIOS}
    assert_rows_match("regression", rerun_rows(
        results, regression.COLUMNS, lambda n: f"{n} ({regression.SCENARIOS[n]})",
        lambda m: regression.METHODS[m][0]))


def test_published_lasa_table_matches_a_rerun_of_its_cheap_rows():
    """KR and LWR on every shape of docs/lasa.md, and the task-oriented fit on two, from the
    shipped recordings: a change to the recordings' loading (smoothing, trimming) or to an
    estimator that moves a published number fails here."""
    from tdmp.app.experiments import lasa

    results = {shape: lasa.evaluate(shape, None, ("kr", "lwr"))[0] for shape in lasa.SHAPES}
    for shape in ("CShape", "Worm"):
        results[shape].update(lasa.evaluate(shape, None, ("task",))[0])
    assert_rows_match("lasa", rerun_rows(results, lasa.COLUMNS, lambda n: f"LASA {n}",
                                         lambda m: lasa.METHODS[m]))
