"""Run the bad-input catalogue (tests/bad_inputs.py) and write docs/bad_inputs.md.

Usage::

    python scripts/bad_inputs_table.py
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from bad_inputs import CASES  # noqa: E402

from tdmp.cli import main  # noqa: E402
from tdmp.io import atomic_write  # noqa: E402

EDGE_ROWS = [
    ("query far outside the domain (1e8, or 1e300 from every kernel)",
     "finite movements: the RBF softmax is max-shifted, and when every squared distance "
     "overflows the nearest kernel (in log-distance) takes all the weight"),
    ("queries in micro- or mega-units (x 1e-6, x 1e6)",
     "the same LWR movements as in units (to 1e-4 of the path length)"),
    ("duplicate queries with different movements",
     "KR and LWR answer with their mean there; the task-oriented model fits one feasible "
     "movement"),
    ("a single demonstration", "KR reproduces it everywhere; LWR says it needs at least 2"),
    ("N >= M kernels", 'refused: "n_kernels: must be < the number of demonstrations"'),
    ("IPOPT iteration limit, OSQP iteration limit, PI2 rollout costs overflowing",
     "a `TdmpError` naming the solver's status (forced in tests/test_bad_inputs.py)"),
    ("random bytes or random arrays to every loader",
     "a one-line `TdmpError` or a valid object (hypothesis)"),
]
EDGE_CASES = ("\n## Numerical edge cases (tests/test_edge_cases.py)\n\n"
              "| case | what tdmp does |\n|---|---|\n"
              + "".join(f"| {case} | {result} |\n" for case, result in EDGE_ROWS))


def run(name, build):
    """One case in a fresh directory; the environment and working directory are restored
    after it (some cases change them, as a problem file may)."""
    environment, cwd = os.environ.copy(), os.getcwd()
    try:
        return _run(build)
    finally:
        os.environ.clear()
        os.environ.update(environment)
        os.chdir(cwd)


def _run(build):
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
        if code in (0, None) or written or len(message.splitlines()) != 1:
            raise SystemExit(f"case {name!r} is not handled cleanly (exit {code}, output "
                             f"{written}, message {message!r}); fix it before the table")
        cell = message.replace("|", "\\|")
        rows.append(f"| {name} | `tdmp {command}` | {code} | {'yes' if written else 'none'} | "
                    f"{cell} |")
    text = ("# Bad inputs and what they get\n\n"
            "Every case of `tests/bad_inputs.py`, run through the command line by\n"
            "`python scripts/bad_inputs_table.py` (which wrote this page) and checked by\n"
            "`tests/test_bad_inputs.py`: one line on stderr, no traceback, a non-zero exit, no\n"
            "output file, no temporary file left and no input changed. Temporary paths are\n"
            "shown as `<tmp>`. What argv alone cannot drive (SIGTERM while writing, SIGTERM to\n"
            "a sweep and its workers, a file size limit, a read-only directory, the umask, a\n"
            "problem file that changes directory) is in `tests/test_signals_and_files.py`.\n\n"
            + "\n".join(rows) + "\n" + EDGE_CASES)
    atomic_write(ROOT / "docs" / "bad_inputs.md", lambda f: f.write(text.encode()))
    print(f"wrote docs/bad_inputs.md ({len(CASES)} cases)")


if __name__ == "__main__":
    main_table()
