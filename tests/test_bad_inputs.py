"""Every bad input of the catalogue: one line, no traceback, non-zero exit, no output file."""

import os
from pathlib import Path

import numpy as np
import pytest
from bad_inputs import CASES, PAGE_MARKERS, table_row

import tdmp
from tdmp.app.cli import build_parser, main

DOCS_PAGE = Path(__file__).resolve().parent.parent / "docs" / "bad_inputs.md"


def _documented_rows() -> dict:
    """docs/bad_inputs.md's table: case name -> its line."""
    text = DOCS_PAGE.read_text(encoding="utf-8")
    begin, end = PAGE_MARKERS
    lines = text.split(begin)[1].split(end)[0].strip().splitlines()[2:]
    return {line.split(" | ")[0][2:]: line for line in lines}


DOCUMENTED = _documented_rows()


def _snapshot(root):
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file() and not p.is_symlink()}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_gets_one_line_and_no_output(name, tmp_path, capsys):
    saved_environment = os.environ.copy()
    cwd = os.getcwd()
    try:
        argv = CASES[name](tmp_path)
        capsys.readouterr()                        # drop what building the case printed
        before = _snapshot(tmp_path)
        try:
            code = main(argv)
        except SystemExit as exc:                  # argparse errors exit directly
            code = exc.code
    finally:
        os.environ.clear()
        os.environ.update(saved_environment)
        os.chdir(cwd)
    err = capsys.readouterr().err.strip()
    assert code not in (0, None)
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err and err.startswith("tdmp")
    written = [p for p in tmp_path.glob("out*") if p.is_file() or any(p.iterdir())]
    assert written == [], f"{name} left {written}"
    # No input changed, and no temporary file left anywhere under the case's directory.
    after = _snapshot(tmp_path)
    assert {p: after.get(p) for p in before} == before, f"{name} changed an input"
    assert not [p for p in after if p.name.endswith(".tmp")], f"{name} left a temporary file"
    # What docs/bad_inputs.md says this case gets is what it gets.
    row = table_row(name, argv[0], code, written, err.replace(str(tmp_path), "<tmp>"))
    assert DOCUMENTED.get(name) == row, ("docs/bad_inputs.md is stale; rebuild it with "
                                         "`python tests/bad_inputs.py`")


def test_the_catalogue_reaches_every_command_and_the_docs_every_case():
    assert sorted(DOCUMENTED) == sorted(CASES)
    commands = {row.split(" | ")[1].strip("`").split()[1] for row in DOCUMENTED.values()}
    subcommands = next(action for action in build_parser()._actions
                       if action.dest == "command").choices
    assert sorted(commands) == sorted(subcommands)


def test_forced_solver_failures_are_reported():
    # IPOPT: iteration limit.
    from helpers import planar_problem

    problem = planar_problem(np.linspace(0, 3, 6), tdmp.Circle(center=(0.4, 4.0), radius=0.5))
    with pytest.raises(tdmp.TdmpError, match=r"IPOPT failed \(Maximum_Iterations_Exceeded\)"):
        tdmp.TaskOrientedRegression(n_kernels=3, optimise_kernels=True,
                                    max_iterations=2).fit(problem)
    # OSQP: iteration limit inside a QP refinement step (a demonstration through the circle).
    from helpers import straight_problem

    crossing = straight_problem()
    with pytest.raises(tdmp.TdmpError, match="OSQP maximum iterations reached"):
        tdmp.QPRefinement(osqp={"max_iter": 1, "check_termination": 1}).refine(crossing, 1)
    # PI2: an exploration so large that rollout costs would overflow is refused up front.
    with pytest.raises(tdmp.TdmpError, match="too large"):
        tdmp.PI2(exploration=1e200, n_updates=2, random_state=0)


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

WORDS = st.sampled_from(["fit", "generate", "refine", "experiment", "sweep", "demo", "--method",
                         "--out", "--queries", "--strict", "--workers", "--list", "kr", "qp",
                         "x.npz", "-1", "nan", ""])


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(WORDS, st.text(max_size=12)), max_size=6))
def test_random_command_lines_never_raise(tmp_path, monkeypatch, capsys, argv):
    """Random arguments: an exit status and at most one error line, never a traceback."""
    monkeypatch.chdir(tmp_path)
    if argv[:1] == ["demo"] or argv[:1] == ["experiment"] and len(argv) > 1:
        argv = argv[:1] + ["--bogus-option"]   # keep the random runs from doing real work
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code not in (0, None) or not err
    assert "Traceback" not in err
