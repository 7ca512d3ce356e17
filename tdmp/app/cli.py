"""The ``tdmp`` command line.

Every user-facing failure is a :class:`tdmp.TdmpError`; :func:`main` prints its one-line
message to stderr and exits with status 2, and no command leaves a partial output file.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

from ..util.validation import (
    ExtrapolationWarning,
    TdmpError,
    exception_line,
    format_point,
    outside_bounds,
)

__all__ = ["main"]


def _demo(args) -> None:
    from .demo import run_demo

    run_demo(Path(args.out))


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_not_an_input(out, problem, *inputs) -> None:
    """Refuse an output path that names one of the command's inputs (it would be replaced):
    the problem file, the demonstrations file it loaded, a model, the queries."""
    out = Path(out)
    source = Path(problem.demos.source)
    named = [Path(p) for p in inputs if p is not None]
    if source.is_file():
        named.append(source)
    for path in named:
        try:
            same = out.resolve() == path.resolve()
        except (OSError, RuntimeError):   # a loop of symlinks: the write reports it
            same = False
        if _same_file(out, path) or same:
            raise TdmpError(f"--out {out}: is an input of this command ({path}); writing "
                            f"there would replace it")


#: Arguments that name files or directories, resolved before a problem file runs (one that
#: calls os.chdir must not move the output elsewhere).
_PATH_ARGUMENTS = ("problem", "model", "queries", "out", "sweep", "docs")
#: Commands whose --out is a file (not a directory).
_FILE_OUTPUT = ("fit", "generate", "refine")


def _resolve_paths(args) -> None:
    for name in _PATH_ARGUMENTS:
        value = getattr(args, name, None)
        if value is None:
            continue
        if not value:
            raise TdmpError(f"--{name}: empty; give a path")
        if "\0" in value:
            raise TdmpError(f"--{name}: contains a NUL character")
        too_long = [part for part in Path(value).parts if len(os.fsencode(part)) > 255]
        if too_long:
            raise TdmpError(f"--{name}: the name {too_long[0][:40]}... is longer than a file "
                            f"name can be (255 bytes)")
        if name == "out" and args.command in _FILE_OUTPUT and value.endswith(("/", os.sep)):
            raise TdmpError(f"--out {value}: names a directory; give a file name (say "
                            f"{value}model.npz)")
        setattr(args, name, str(Path(value).absolute()))
    if getattr(args, "seed", None) is not None and args.seed < 0:
        raise TdmpError(f"--seed: expected an integer >= 0, got {args.seed}")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every cleanup that handles an interrupt (temporary
    files, sweep workers) runs for it too."""


@contextmanager
def _terminate_as_interrupt():
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL):
        yield
        return

    def handler(signum, frame):
        raise Terminated

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _warn(message: str) -> None:
    print(f"tdmp: warning: {message}", file=sys.stderr)


def _fit(args) -> None:
    from ..models import make_estimator
    from ..problem.definition import load_problem
    from ..util.params import parse_settings

    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem)
    model = make_estimator(args.method, random_state=args.seed, **parse_settings(args.param))
    started = time.perf_counter()
    model.fit(problem)
    seconds = time.perf_counter() - started
    model.save(args.out)
    print(f"fitted {args.method} on {problem.demos.n_demos} demonstrations in {seconds:.2f} s: "
          f"{model.summary()}; wrote {args.out}")


def _generate(args) -> None:
    import numpy as np

    from ..models import load_model
    from ..problem.definition import load_problem
    from ..util.io import read_queries

    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem, args.model, args.queries)
    model = load_model(args.model)
    model.check_compatible(problem, where=str(args.model))
    queries = read_queries(args.queries, query_dim=problem.task.query_dim)
    _, message = outside_bounds(queries, problem.task.query_bounds)
    if message:
        if args.strict:
            raise TdmpError(f"{args.queries}: {message}; refused under --strict")
        _warn(f"{message}; generating them anyway (extrapolation)")
    with warnings.catch_warnings():   # said above, in the command line's words
        warnings.simplefilter("ignore", ExtrapolationWarning)
        generated = model.generate(queries, problem=problem)
    generated.save(args.out)
    collisions = int(np.sum(generated.min_clearance < 0))
    close = int(np.sum(generated.min_clearance < problem.task.clearance))
    limits = ("" if generated.limit_margin is None else
              f"; {int(np.sum(generated.limit_margin < 0))} cross a joint limit")
    print(f"generated {len(queries)} movements with {model.method}; {collisions} collide, "
          f"{close} come within the clearance {problem.task.clearance:g}{limits}; "
          f"wrote {args.out}")


def _refine(args) -> None:
    import numpy as np

    from ..problem.definition import load_problem
    from ..refine.demonstrations import make_refiner, refine_demonstrations
    from ..util.params import parse_settings

    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem)
    refiner = make_refiner(args.method, random_state=args.seed, **parse_settings(args.param))
    refined = refine_demonstrations(problem, refiner)
    clearance = problem.task.clearance
    bad = np.flatnonzero(~refined.feasible)
    if bad.size:
        first = int(bad[0])
        message = (f"{bad.size} of {len(refined.feasible)} refined demonstrations come closer "
                   f"than the clearance {clearance:g} (first: demonstration {first}, query "
                   f"{format_point(problem.demos.queries[first])}, "
                   f"{refined.min_clearance[first]:.3g})")
        if not args.allow_infeasible:
            raise TdmpError(f"{message}; nothing written (--allow-infeasible writes anyway)")
        _warn(message)
    refined.save(args.out)
    lower = int(np.sum(refined.cost < refined.initial_cost))
    higher = int(np.sum(refined.cost > refined.initial_cost))
    print(f"refined {len(refined.cost)} demonstrations with {args.method} in "
          f"{refined.seconds.sum():.2f} s ({int(refined.rollouts.sum())} rollouts): mean cost "
          f"{refined.initial_cost.mean():.4g} -> {refined.cost.mean():.4g} (lower on {lower}, "
          f"higher on {higher}), minimum clearance {refined.min_clearance.min():.4g}; "
          f"wrote {args.out}")


def _experiment(args) -> None:
    from .experiments import (
        DOCUMENTED,
        EXPERIMENTS,
        check_docs,
        check_out,
        run_experiment,
        update_docs,
    )

    if args.list:
        if args.name is not None or args.all:
            raise TdmpError(f"--list takes no experiment name (got "
                            f"{args.name if args.name is not None else '--all'!r})")
        for option in ("out", "docs"):
            if getattr(args, option) is not None:
                raise TdmpError(f"--list writes nothing; --{option} goes with an experiment")
        width = max(len(name) for name in EXPERIMENTS)
        for name, experiment in EXPERIMENTS.items():
            print(f"{name:<{width}}  {experiment.description}")
        return
    if args.all:
        if args.name is not None:
            raise TdmpError(f"--all runs every documented experiment; got a name too "
                            f"({args.name!r})")
        names = DOCUMENTED
    elif args.name is None:
        raise TdmpError("name an experiment (or --all), or use --list to see them")
    elif args.name not in EXPERIMENTS:
        raise TdmpError(f"unknown experiment {args.name!r}; known: {', '.join(EXPERIMENTS)}")
    else:
        names = (args.name,)
    outs = {name: Path(args.out or "results") / name if args.all
            else Path(args.out or f"results/{name}") for name in names}
    for name in names:           # a bad --docs or --out fails now, not after a long run
        if args.docs is not None:
            check_docs(name, args.docs)
            images = (Path(args.docs) / "img").resolve()
            if outs[name].resolve() == images or images in outs[name].resolve().parents:
                raise TdmpError(f"--out {outs[name]}: inside the docs' figures "
                                f"({images}); the experiment's results go elsewhere")
        check_out(outs[name])
    for name in names:
        out = outs[name]
        started = time.time()
        run_experiment(name, out)
        print(f"wrote {out / 'metrics.json'}, {out / 'table.md'} and figures in {out}",
              flush=True)
        if args.docs is not None:
            written = update_docs(name, out, args.docs, since=started - 1.0)
            print(f"updated {written[0]} and {len(written) - 1} figure(s) in "
                  f"{written[0].parent}/img", flush=True)


def _sweep(args) -> None:
    from .sweep import load_sweep, read_results, run_sweep

    if args.workers < 1:
        raise TdmpError(f"--workers: must be at least 1, got {args.workers}")
    tasks = load_sweep(args.sweep)
    out = Path(args.out)
    started = time.perf_counter()
    try:
        results = run_sweep(tasks, out, workers=args.workers, scheduler=args.scheduler,
                            progress=not args.quiet)
    except KeyboardInterrupt as exc:
        done = len(read_results(out / "results.jsonl"))
        how = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"tdmp sweep: {how}; {done} of {len(tasks)} tasks are in "
              f"{out / 'results.jsonl'}; rerun the same command to resume", file=sys.stderr)
        raise SystemExit(143 if isinstance(exc, Terminated) else 130) from None
    keys = {task.key for task in tasks}
    results = [r for r in results if r["key"] in keys]
    errors = sum(1 for r in results if r.get("status") != "ok")
    print(f"sweep: {len(results)} of {len(tasks)} tasks in {out / 'results.jsonl'} "
          f"({errors} failed fits recorded as errors); {time.perf_counter() - started:.1f} s")


class _OneLineParser(argparse.ArgumentParser):
    """Argument errors as one line (the contract), with a pointer to --help."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _command(commands, name: str, run, **texts) -> argparse.ArgumentParser:
    """Subcommand ``name`` (``texts``: its help and description); ``run(args)`` does it."""
    parser = commands.add_parser(name, **texts)
    parser.set_defaults(run=run)
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="tdmp", description="Task-oriented generalization of Dynamic Movement Primitives.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                     parser_class=_OneLineParser)
    demo = _command(
        commands, "demo", _demo,
        help="every method on the singular-obstacle scenario: a table and a figure",
        description="Fit KR, LWR, one task-oriented model and model switching to the "
                    "singular-obstacle scenario (the paper's Figs. 1 and 6), print a table of "
                    "fit times and collisions over a dense query grid, and write "
                    "OUT/demo.png.")
    demo.add_argument("--out", default="tdmp-demo", help="output directory (default: %(default)s)")

    fit = _command(
        commands, "fit", _fit,
        help="fit a generaliser to a problem's demonstrations",
        description="Fit a query-to-DMP generaliser and write a model file.")
    fit.add_argument("problem", help="problem file (Python, defines `problem`)")
    from ..util.names import GENERALIZER_NAMES

    fit.add_argument("--method", required=True, choices=GENERALIZER_NAMES,
                     help="kr: kernel regression (tricube); lwr: RBF-based LWR with "
                          "leave-one-out hyperparameters; task: one task-oriented model "
                          "(eq. 18, CasADi/IPOPT); switching: Algorithm 1 (refinement, EM "
                          "over local task-oriented models)")
    fit.add_argument("--out", required=True, help="model file to write (.npz)")
    fit.add_argument("--seed", type=int, default=0,
                     help="random_state of methods that sample (switching with PI2 "
                          "refinement; the others are deterministic)")
    fit.add_argument("--param", action="append", metavar="NAME=VALUE",
                     help="a setting of the method's estimator (repeatable; VALUE is JSON "
                          "or a plain word), say --param n_kernels=5 --param m_step=lwr; "
                          "unknown names are refused")

    generate = _command(
        commands, "generate", _generate,
        help="generate movements for queries with a fitted model",
        description="Roll out a fitted model's movements for the queries in a CSV file.")
    generate.add_argument("problem", help="problem file the model was fitted on")
    generate.add_argument("model", help="model file written by `tdmp fit`")
    generate.add_argument("--queries", required=True, help="queries CSV, one query per line")
    generate.add_argument("--out", required=True, help="trajectories file to write (.npz)")
    generate.add_argument("--strict", action="store_true",
                          help="refuse queries outside the task's query_bounds")

    from ..util.names import REFINERS

    refine = _command(
        commands, "refine", _refine,
        help="refine every demonstration for the task cost and constraints",
        description="Adjust each demonstration's DMP weights for the task cost under the "
                    "clearance constraints (Algorithm 1, step 1) and write a demonstrations "
                    "file with the refined movements.")
    refine.add_argument("problem", help="problem file (Python, defines `problem`)")
    refine.add_argument("--method", required=True, choices=list(REFINERS),
                        help="; ".join(f"{k}: {v}" for k, v in REFINERS.items()))
    refine.add_argument("--out", required=True, help="refined demonstrations file (.npz)")
    refine.add_argument("--seed", type=int, default=0, help="random_state of the sampling methods")
    refine.add_argument("--param", action="append", metavar="NAME=VALUE",
                        help="a setting of the refiner (repeatable; VALUE is JSON or a plain "
                             "word), say --param n_updates=50")
    refine.add_argument("--allow-infeasible", action="store_true",
                        help="write the file even if some refined movement violates the "
                             "clearance (a warning line names the first)")

    experiment = _command(
        commands, "experiment", _experiment,
        help="run one of the paper's experiments (metrics.json and figures)",
        description="Run a registered experiment: it writes DIR/metrics.json, DIR/table.md and "
                    "paper-style PNG figures.")
    experiment.add_argument("name", nargs="?", help="experiment name (see --list)")
    experiment.add_argument("--list", action="store_true",
                            help="name every experiment with a one-line description")
    experiment.add_argument("--all", action="store_true",
                            help="run every experiment that has a docs page, in turn (with "
                                 "--docs docs: rebuild every table and figure of docs/)")
    experiment.add_argument("--out", help="output directory (default: results/NAME; with "
                                          "--all, the parent of one directory per experiment)")
    experiment.add_argument("--docs", help="also put the table and figures into this docs "
                                           "directory (experiments with a docs page)")

    sweep = _command(
        commands, "sweep", _sweep,
        help="run a grid of problems x methods x settings x seeds (resumable)",
        description="Run every task of a sweep file; finished tasks are appended to "
                    "OUT/results.jsonl, and a rerun resumes where an interrupted sweep stopped.")
    sweep.add_argument("sweep", help="sweep file (.toml)")
    sweep.add_argument("--out", required=True, help="output directory")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    where.add_argument("--scheduler",
                       help="address of a Dask distributed scheduler (needs tdmp[dask])")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        print(f"tdmp {args.command}: error: unrecognized arguments: {' '.join(unknown)} (see "
              f"tdmp {args.command} --help)", file=sys.stderr)
        return 2
    try:
        # numpy's RuntimeWarnings (an overflow in a rejected candidate, say) would add lines
        # to the contract's one-line errors; results are checked for finiteness instead.
        with _terminate_as_interrupt(), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            _resolve_paths(args)
            args.run(args)
    except TdmpError as exc:
        print(f"tdmp {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except MemoryError as exc:
        print(f"tdmp {args.command}: error: out of memory ({exception_line(exc)}); use "
              f"smaller sizes", file=sys.stderr)
        return 2
    except Terminated:
        print(f"tdmp {args.command}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"tdmp {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        # A file tdmp wrote names itself; without a name it was stdout (closed or full), and
        # the output file, if any, is complete.
        where = (f"{exc.filename}: cannot write" if exc.filename
                 else "cannot print the summary")
        print(f"tdmp {args.command}: error: {where} ({exc.strerror or exc})", file=sys.stderr)
        return 2
    return 0


def _one_line(message: str) -> str:
    """A message on one line, whatever a user's exception put into it (and printable: a
    file name that is not UTF-8 is shown with escapes)."""
    line = " ".join(part.strip() for part in message.splitlines() if part.strip())
    return line.encode("utf-8", "backslashreplace").decode("utf-8")


if __name__ == "__main__":
    sys.exit(main())
