"""Run the bad-input catalogue (tests/bad_inputs.py) and write docs/bad_inputs.md.

Usage::

    python scripts/bad_inputs_table.py
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from bad_inputs import CASES  # noqa: E402

from tdmp.cli import main  # noqa: E402
from tdmp.io import atomic_write  # noqa: E402


def run(name, build):
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):
            argv = build(Path(tmp))
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
        written = [p.name for p in Path(tmp).glob("out*")
                   if p.is_file() or (p.is_dir() and any(p.iterdir()))]
        message = err.getvalue().strip().replace(tmp, "<tmp>")
        return argv[0], code, written, message


def main_table() -> None:
    rows = ["| bad input | command | exit | output file | message |", "|---|---|---|---|---|"]
    for name, build in CASES.items():
        command, code, written, message = run(name, build)
        cell = message.replace("|", "\\|")
        rows.append(f"| {name} | `tdmp {command}` | {code} | {'yes' if written else 'none'} | "
                    f"{cell} |")
    text = ("# Bad inputs and what they get\n\n"
            "Every case of `tests/bad_inputs.py`, run through the command line by\n"
            "`python scripts/bad_inputs_table.py` (which wrote this page) and checked by\n"
            "`tests/test_bad_inputs.py`: one line on stderr, no traceback, a non-zero exit and\n"
            "no output file. Temporary paths are shown as `<tmp>`.\n\n"
            + "\n".join(rows) + "\n")
    atomic_write(ROOT / "docs" / "bad_inputs.md", lambda f: f.write(text.encode()))
    print(f"wrote docs/bad_inputs.md ({len(CASES)} cases)")


if __name__ == "__main__":
    main_table()
