
from tdmp.cli import main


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


def test_cli_error_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo", "--out", str(blocker / "sub")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("tdmp demo: error:") and "\n" not in err


def test_experiment_list_and_one_experiment(tmp_path, capsys):
    from tdmp.experiments import EXPERIMENTS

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
