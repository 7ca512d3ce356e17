"""``python -m tdmp``: the command line, as the ``tdmp`` script runs it."""

from tdmp.app.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
