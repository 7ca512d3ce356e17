import numpy as np

from tdmp.cli import main


def test_demo_writes_figure_and_reports(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "out")]) == 0
    figure = tmp_path / "out" / "demo.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    rows = [line.split() for line in text.splitlines() if line.strip()[:1] in "-0123456789"]
    errors = np.array([float(row[1]) for row in rows if len(row) == 3])
    assert errors.size == 12 and np.all(errors < 0.01)


def test_cli_error_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo", "--out", str(blocker / "sub")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("tdmp demo: error:") and "\n" not in err
