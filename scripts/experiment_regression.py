"""Run every scenario of :mod:`tdmp.experiments.regression` (see its docstring).

Usage::

    python scripts/experiment_regression.py [--out DIR]
"""

import argparse

from tdmp.experiments import regression


def main() -> None:
    parser = argparse.ArgumentParser(description=regression.__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/regression", help="output directory")
    args = parser.parse_args()
    regression.run(args.out)


if __name__ == "__main__":
    main()
