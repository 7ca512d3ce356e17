"""Run every scenario of :mod:`tdmp.experiments.comparison` (see its docstring).

Usage::

    python scripts/experiment_switching.py [--out DIR]
"""

import argparse

from tdmp.experiments import comparison


def main() -> None:
    parser = argparse.ArgumentParser(description=comparison.__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/comparison", help="output directory")
    args = parser.parse_args()
    comparison.run(args.out)


if __name__ == "__main__":
    main()
