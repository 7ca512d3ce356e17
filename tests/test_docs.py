"""The tutorial's code blocks run as written, in order, and what it claims holds."""

import re
from pathlib import Path

import numpy as np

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
