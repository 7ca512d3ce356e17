import pytest

import tdmp
from tdmp.app.cli import main


def test_demo_writes_figure_and_reports(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "out")]) == 0
    figure = tmp_path / "out" / "demo.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in text.splitlines()
            if line.split() and line.split()[0] in ("kr", "lwr", "task", "switching")}
    assert set(rows) == {"kr", "lwr", "task", "switching"}
    assert int(rows["kr"][0]) > 0 and int(rows["lwr"][0]) > 0      # they collide near q = 0
    assert rows["switching"][:2] == ["0", "0"]                      # switching does not
    assert float(rows["switching"][2]) >= 0.1
    # the task fit's failure is reported with its own message (issue 31)
    assert rows["task"][:2] == ["fit", "failed"]
    assert "pass obstacle 0 different ways" in text and "use --method switching" in text


def test_cli_error_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo", "--out", str(blocker / "sub")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("tdmp demo: error:") and "\n" not in err


def test_experiment_list_and_one_experiment(tmp_path, capsys):
    from tdmp.app.experiments import EXPERIMENTS

    assert main(["experiment", "--list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(EXPERIMENTS)
    out = tmp_path / "arm"
    assert main(["experiment", "arm-circles", "--out", str(out)]) == 0
    import json

    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["arm_circles"]) == {"kr", "lwr", "task", "switching"}
    assert (out / "switching_arm_circles.png").read_bytes()[:4] == b"\x89PNG"
    assert "| arm_circles" in (out / "table.md").read_text()


def test_experiment_docs_table_replaced_between_markers(tmp_path, capsys):
    from tdmp.app.experiments import markers, update_docs

    out, docs = tmp_path / "out", tmp_path / "docs"
    out.mkdir()
    docs.mkdir()
    (out / "table.md").write_text("| a | b |\n|---|---|\n| 1 | 2 |\n")
    (out / "refinement_curves.png").write_bytes(b"png")
    begin, end = markers("refinement")
    page = docs / "refinement.md"
    page.write_text(f"# Title\n\n{begin}\nold table\n{end}\n\ntext after\n")
    written = update_docs("refinement", out, docs)
    assert page.read_text() == (f"# Title\n\n{begin}\n| a | b |\n|---|---|\n| 1 | 2 |\n{end}\n"
                                "\ntext after\n")
    assert (docs / "img" / "refinement_curves.png").read_bytes() == b"png"
    assert written[0] == page
    # A page without its markers, or an experiment without a page: one line, before running.
    page.write_text("# no markers\n")
    assert main(["experiment", "refinement", "--out", str(out), "--docs", str(docs)]) == 2
    assert "expected one pair of lines" in capsys.readouterr().err
    assert main(["experiment", "boundary", "--docs", str(docs)]) == 2
    assert "has no page in docs/" in capsys.readouterr().err


def test_docs_refinement_page_has_its_markers():
    from pathlib import Path

    from tdmp.app.experiments import check_docs

    docs = Path(__file__).parent.parent / "docs"
    page, head, tail = check_docs("refinement", docs)
    assert "## Comparison" in head and "What it shows" in tail
    page, head, tail = check_docs("regression", docs)
    assert "Columns:" in head and "What it shows" in tail


def test_experiment_all_checks_every_page_first_and_runs_each_into_its_directory(
        tmp_path, capsys, monkeypatch):
    """--all runs every documented experiment into OUT/NAME and updates each page; a docs
    directory missing one page fails before anything runs."""
    import shutil
    from pathlib import Path

    import tdmp.app.experiments as experiments

    docs = tmp_path / "docs"
    shutil.copytree(Path(__file__).parent.parent / "docs", docs)
    (docs / "robots.md").unlink()
    ran = []
    monkeypatch.setattr(experiments, "run_experiment", lambda name, out: ran.append(name))
    assert main(["experiment", "--all", "--docs", str(docs)]) == 2
    assert "no robots.md there" in capsys.readouterr().err and ran == []
    assert main(["experiment", "--all", "boundary"]) == 2
    assert "--all runs every documented experiment" in capsys.readouterr().err

    def fake_run(name, out):
        out.mkdir(parents=True)
        (out / "table.md").write_text(f"| {name} |\n")
        ran.append(name)

    monkeypatch.setattr(experiments, "run_experiment", fake_run)
    shutil.copy(Path(__file__).parent.parent / "docs" / "robots.md", docs / "robots.md")
    assert main(["experiment", "--all", "--out", str(tmp_path / "results"),
                 "--docs", str(docs)]) == 0
    assert ran == list(experiments.DOCUMENTED)
    for name in ran:
        page = (docs / experiments.EXPERIMENTS[name].doc).read_text()
        assert f"| {name} |" in page
        assert (tmp_path / "results" / name / "table.md").is_file()


def test_experiment_refuses_bad_outputs_before_running_or_touching_docs(tmp_path, capsys,
                                                                       monkeypatch):
    """A file in the way of one experiment's output directory, a directory where a figure
    goes, --out inside docs/img, and --list with options: one line each, before any
    experiment runs or any docs page or figure changes."""
    import shutil
    from pathlib import Path

    import tdmp.app.experiments as experiments

    docs = tmp_path / "docs"
    shutil.copytree(Path(__file__).parent.parent / "docs", docs)
    before = {p: p.read_bytes() for p in docs.rglob("*") if p.is_file()}
    ran = []
    monkeypatch.setattr(experiments, "run_experiment", lambda name, out: ran.append(name))
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "task").write_text("in the way")
    assert main(["experiment", "--all", "--out", str(tmp_path / "results"),
                 "--docs", str(docs)]) == 2
    assert "a file is in the way" in capsys.readouterr().err
    assert main(["experiment", "regression", "--out", str(docs / "img" / "run"),
                 "--docs", str(docs)]) == 2
    assert "inside the docs' figures" in capsys.readouterr().err
    for option in (["--out", str(tmp_path / "x")], ["--docs", str(docs)]):
        assert main(["experiment", "--list", *option]) == 2
        assert "--list writes nothing" in capsys.readouterr().err
    assert ran == []
    # A figure whose target is a directory: refused before any figure is replaced.
    out = tmp_path / "out"
    out.mkdir()
    (out / "table.md").write_text("| a |\n")
    (out / "regression_boundary.png").write_bytes(b"new")
    (out / "regression_irregular.png").write_bytes(b"new")
    (docs / "img" / "regression_irregular.png").unlink()
    (docs / "img" / "regression_irregular.png").mkdir()
    with pytest.raises(tdmp.TdmpError, match="is not a file; the figure"):
        experiments.update_docs("regression", out, docs)
    assert (docs / "img" / "regression_boundary.png").read_bytes() == before[
        docs / "img" / "regression_boundary.png"]
    assert (docs / "regression.md").read_bytes() == before[docs / "regression.md"]
