"""Run every scenario of :mod:`tdmp.experiments.refinement` (see its docstring).

Usage::

    python scripts/compare_refinement.py [--out DIR]
"""

import argparse

from tdmp.experiments import refinement


def main() -> None:
    parser = argparse.ArgumentParser(description=refinement.__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/refinement", help="output directory")
    args = parser.parse_args()
    refinement.run(args.out)


if __name__ == "__main__":
    main()
