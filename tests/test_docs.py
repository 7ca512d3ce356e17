"""The tutorial's code blocks run as written, in order, and what it claims holds."""

import re
from pathlib import Path

import numpy as np
import pytest

import tdmp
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
UNPINNED = {"fit s", "generate s"}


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


#: The methods of docs/switching.md's comparison table, and the task table's scenarios'
#: further methods (the paper's forms).
COMPARISON_METHODS = ("kr", "lwr", "task", "switching")
TASK_ONLY_METHODS = ("lwr-average", "task-absolute", "task-kernels")


def _table_methods(name: str) -> list[tuple[str, str]]:
    """(scenario, method) pairs whose rows the comparison and task tables publish."""
    from tdmp.app.experiments import task

    extra = TASK_ONLY_METHODS if name in task.SCENARIOS else ()
    return [(name, m) for m in COMPARISON_METHODS + extra]


def test_the_comparison_and_task_tables_have_the_rows_of_their_methods():
    from tdmp.app.experiments import comparison, task

    assert set(task.METHODS) == set(COMPARISON_METHODS[:3]) | set(TASK_ONLY_METHODS)
    for name in SCENARIO_NAMES:
        label = f"{name} ({comparison.SCENARIOS[name][0]})"
        assert _scenario_rows("comparison", label) == {
            (label, comparison.METHODS[m][0]) for m in COMPARISON_METHODS}
        if name in task.SCENARIOS:
            assert _scenario_rows("task", label) == {
                (label, comparison.METHODS[m][0]) for m in task.METHODS}


@pytest.mark.parametrize(("name", "method"),
                         [pair for name in SCENARIO_NAMES for pair in _table_methods(name)])
def test_published_comparison_and_task_rows_match_a_rerun(name, method):
    """Every row of docs/switching.md's comparison table and of docs/task.md's table (every
    method: KR, LWR, the task-oriented fit, switching and the paper's forms) recomputed on
    the published grids, one method a test (so that the workers share them): a change that
    moves a published number fails here."""
    from tdmp.app.experiments import comparison, task

    label = f"{name} ({comparison.SCENARIOS[name][0]})"
    results = comparison.evaluate(name, (method,))[4]
    tables = [("comparison", comparison.COLUMNS)] if method in COMPARISON_METHODS else []
    if name in task.SCENARIOS and method in task.METHODS:
        tables.append(("task", task.COLUMNS))
    assert tables
    for experiment, columns in tables:
        assert_rows_match(experiment, rerun_rows({name: results}, columns, lambda n: label,
                                                 lambda m: comparison.METHODS[m][0]))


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


@pytest.mark.parametrize("name", list(SCENARIO_NAMES))
def test_published_m_step_rows_of_the_scenarios_match_a_rerun(name):
    """docs/switching.md's M-step table, the rows of the paper's scenarios (both M-steps;
    the generated families' rows, 36 switching fits, are the benchmark's and not rerun)."""
    from tdmp.app.experiments import switching

    problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
    grid = switching.scenario_grid(name, problem)
    rows = {m: switching.scenario_row(switching.fit_and_check(problem, grid, m))
            for m in switching.M_STEPS}
    label = f"{name} ({switching.SCENARIOS[name][0]})"
    published = published_rows("switching-m-step")
    for m_step, row in rows.items():
        key = (label, switching.M_STEPS[m_step])
        for field, header, _ in switching.COLUMNS:
            if header in UNPINNED:
                continue
            assert cells_agree(published[key][header], str(row[field])), (
                f"docs table of `tdmp experiment switching-m-step` is stale at {key}, "
                f"{header!r}: published {published[key][header]}, now {row[field]}")


def test_published_pose_table_matches_a_rerun():
    """docs/pose.md's table, every method; the orientation errors at the goal and of the
    norm are rounding (1e-12 and 1e-16 printed), so those hold below 1e-9."""
    from tdmp.app.experiments import pose

    name = "pose_pour"
    results = {name: pose.evaluate(name)[2]}
    rounding = {"goal orientation error (max, deg)", "max abs(norm - 1)"}
    rerun = rerun_rows(results, pose.COLUMNS, lambda n: f"{n} ({pose.SCENARIOS[n][0]})",
                       lambda m: pose.METHODS[m][0])
    published = published_rows("pose")
    assert set(rerun) == set(published)
    for key, cells in rerun.items():
        for column, value in cells.items():
            if column in UNPINNED:
                continue
            if column in rounding:
                assert float(value) < 1e-9 and float(published[key][column]) < 1e-9
            else:
                assert cells_agree(published[key][column], value), (key, column, value)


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
