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
    named = [Path(p) for p in inputs if p is not None]
    source = None if problem is None else Path(problem.demos.source)
    if source is not None and source.is_file():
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
_FILE_OUTPUT = ("fit", "generate", "refine", "plot", "import")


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
        if name == "problem":
            value = _scenario_or_path(value)
        setattr(args, name, str(Path(value).absolute()))
    if getattr(args, "seed", None) is not None and args.seed < 0:
        raise TdmpError(f"--seed: expected an integer >= 0, got {args.seed}")


def _scenario_or_path(value: str) -> str:
    """A problem argument: a path, or the name of a shipped scenario (``singular_obstacle``)
    where no file of that name exists, as in sweep files."""
    from ..problem.scenarios import problem_path

    return str(problem_path(value))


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


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as the command line's one line (``tdmp: warning: ...``), not Python's two
    (the source line that raised it is of no use to a user of the command)."""
    _warn(_one_line(str(message)))


def _duration(seconds: float) -> str:
    """A wall time as people read it: milliseconds below a second."""
    return f"{seconds * 1e3:.1f} ms" if seconds < 1.0 else f"{seconds:.2f} s"


def _fit(args) -> None:
    from ..models import make_estimator
    from ..problem.files import load_problem
    from ..util.params import parse_settings

    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem)
    model = make_estimator(args.method, random_state=args.seed, progress=not args.quiet,
                           **parse_settings(args.param))
    # The fit alone (imitating the demonstrations included): not the interpreter's start,
    # the imports, loading the problem or writing the model.
    started = time.perf_counter()
    model.fit(problem)
    seconds = time.perf_counter() - started
    model.save(args.out)
    print(f"fitted {args.method} on {problem.demos.n_demos} demonstrations in "
          f"{_duration(seconds)}: {model.summary()}; wrote {args.out}")


def _generate(args) -> None:
    import numpy as np

    from ..models import load_model
    from ..problem.files import load_problem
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
    if generated.task_goal_error is not None and len(queries):
        error = generated.task_goal_error
        limits += (f"; they end {np.median(error):.3g} from the task_goal at the median, "
                   f"{error.max():.3g} at most")
    print(f"generated {len(queries)} movements with {model.method}: {close} come within the "
          f"clearance {problem.task.clearance:g} between their samples or at them, "
          f"{collisions} of these collide{limits}; wrote {args.out}")


def _import(args) -> None:
    from ..problem.demonstration_data import Demonstrations
    from ..problem.recordings import check_resampling, read_recordings
    from ..util.io import read_queries

    _check_not_an_input(args.out, None, args.queries, *args.recordings)
    check_resampling(args.samples, args.trim, None, "--{}")
    columns = None if args.columns is None else [c.strip() for c in args.columns.split(",")]
    times, positions, names = read_recordings(args.recordings, topic=args.topic,
                                              columns=columns)
    queries = read_queries(args.queries)
    if len(queries) != len(args.recordings):
        raise TdmpError(f"{args.queries}: {len(queries)} queries for "
                        f"{len(args.recordings)} recording(s); the i-th line is the i-th "
                        f"recording's query")
    demos = Demonstrations.from_recordings(
        queries, positions, times, samples=args.samples, trim=args.trim,
        smoothing=None if args.no_smoothing else "auto",
        source="tdmp import", names=args.recordings)
    demos.save(args.out)
    print(f"imported {demos.n_demos} recordings ({', '.join(names)}): {demos.times.size} "
          f"samples over {demos.times[-1]:.3g} s each (their motions, the rest trimmed, "
          f"last {demos.durations.min():.3g} to {demos.durations.max():.3g} s); wrote "
          f"{args.out}")


def _refine(args) -> None:
    import numpy as np

    from ..problem.files import load_problem
    from ..refine.demonstrations import make_refiner, refine_demonstrations
    from ..util.params import parse_settings

    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem)
    refiner = make_refiner(args.method, random_state=args.seed, **parse_settings(args.param))
    refined = refine_demonstrations(problem, refiner, progress=not args.quiet)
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


def _plot(args) -> None:
    from ..problem.files import load_problem
    from ..util.grid import query_grid
    from ..util.io import read_queries
    from .plotting import FIGURE_FORMATS

    suffix = Path(args.out).suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise TdmpError(f"--out {args.out}: expected a figure file ending in "
                        f"{', '.join(FIGURE_FORMATS)}")
    if args.model is None and (args.queries is not None or args.grid is not None):
        raise TdmpError(f"--{'queries' if args.queries is not None else 'grid'}: says where "
                        f"to draw a model's movements; name a MODEL file too")
    if args.grid is not None and not 2 <= args.grid <= 1000:
        raise TdmpError(f"--grid: expected an integer from 2 to 1000, got {args.grid}")
    problem = load_problem(args.problem)
    _check_not_an_input(args.out, problem, args.problem, args.model, args.queries)
    model = queries = None
    if args.model is not None:
        from ..models import load_model

        model = load_model(args.model)
        model.check_compatible(problem, where=str(args.model))
        k = problem.task.query_dim
        if args.queries is not None:
            queries = read_queries(args.queries, query_dim=k)
            _, message = outside_bounds(queries, problem.task.query_bounds)
            if message:
                _warn(f"{message}; drawing them anyway (extrapolation)")
        else:
            # a 2-D query: a few panels (values of its second component), many queries each
            default = (25, 9, 4)[min(k, 3) - 1]
            queries = query_grid(problem.task.query_bounds, args.grid or default)
    from .plotting import plot_problem, save_figure

    with warnings.catch_warnings():   # said above, in the command line's words
        warnings.simplefilter("ignore", ExtrapolationWarning)
        fig, summary = plot_problem(problem, model, queries, name=Path(args.problem).stem)
    save_figure(fig, args.out)
    what = f"{problem.demos.n_demos} demonstrations"
    if model is not None:
        drawn = ("" if summary["drawn"] == summary["movements"] else
                 f" ({summary['drawn']} of them drawn, in {summary['panels']} panels)")
        what += f" and {summary['movements']} movements of {model.method}{drawn}"
        if problem.task.has_obstacles:
            what += (f": {summary['below_clearance']} come within the clearance "
                     f"{problem.task.clearance:g}, {summary['collisions']} of these collide")
    print(f"plotted {what}; wrote {args.out}")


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


_PROBLEM_HELP = "problem file (Python, defines `problem`), or a shipped scenario's name"


def _command(commands, name: str, run, *, problem: str | None = None,
             **texts) -> argparse.ArgumentParser:
    """Subcommand ``name`` (``texts``: its help and description); ``run(args)`` does it.

    ``problem``, if given, is the help of its first positional argument, the problem file.
    """
    parser = commands.add_parser(name, **texts)
    parser.set_defaults(run=run)
    if problem is not None:
        parser.add_argument("problem", help=problem)
    return parser


def _add_run_options(parser, *, seed: str, param: str, quiet: str) -> None:
    """The options a solving command shares: its seed, its settings and its progress."""
    parser.add_argument("--seed", type=int, default=0, help=seed)
    parser.add_argument("--param", action="append", metavar="NAME=VALUE",
                        help=f"a setting of the {param} (repeatable; VALUE is JSON or a plain "
                             f"word)")
    parser.add_argument("--quiet", action="store_true", help=quiet)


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
        commands, "fit", _fit, problem=_PROBLEM_HELP,
        help="fit a generaliser to a problem's demonstrations",
        description="Fit a query-to-DMP generaliser and write a model file.")
    from ..util.names import GENERALISER_NAMES

    fit.add_argument("--method", required=True, choices=GENERALISER_NAMES,
                     help="kr: kernel regression (tricube); lwr: RBF-based LWR with "
                          "leave-one-out hyperparameters; task: one task-oriented model "
                          "(eq. 18, CasADi/IPOPT); switching: Algorithm 1 (refinement, EM "
                          "over local task-oriented models)")
    fit.add_argument("--out", required=True, help="model file to write (.npz)")
    _add_run_options(fit, seed="random_state of methods that sample (switching with PI2 "
                               "refinement; the others are deterministic)",
                     param="method's estimator, say --param n_kernels=5 --param m_step=lwr; "
                           "unknown names are refused",
                     quiet="no progress lines on stderr (the task fit's solves, model "
                           "switching's EM rounds); only the final line")

    generate = _command(
        commands, "generate", _generate,
        problem="problem file the model was fitted on (or the shipped scenario's name)",
        help="generate movements for queries with a fitted model",
        description="Roll out a fitted model's movements for the queries in a CSV file.")
    generate.add_argument("model", help="model file written by `tdmp fit`")
    generate.add_argument("--queries", required=True, help="queries CSV, one query per line")
    generate.add_argument("--out", required=True, help="trajectories file to write (.npz)")
    generate.add_argument("--strict", action="store_true",
                          help="refuse queries outside the task's query_bounds")

    from ..util.names import REFINERS

    refine = _command(
        commands, "refine", _refine, problem=_PROBLEM_HELP,
        help="refine every demonstration for the task cost and constraints",
        description="Adjust each demonstration's DMP weights for the task cost under the "
                    "clearance constraints (Algorithm 1, step 1) and write a demonstrations "
                    "file with the refined movements.")
    refine.add_argument("--method", required=True, choices=list(REFINERS),
                        help="; ".join(f"{k}: {v}" for k, v in REFINERS.items()))
    refine.add_argument("--out", required=True, help="refined demonstrations file (.npz)")
    _add_run_options(refine, seed="random_state of the sampling methods",
                     param="refiner, say --param n_updates=50",
                     quiet="no progress on stderr; only the final line")
    refine.add_argument("--allow-infeasible", action="store_true",
                        help="write the file even if some refined movement violates the "
                             "clearance (a warning line names the first)")
    _add_plot(commands)
    _add_import(commands)
    _add_experiment_and_sweep(commands)
    return parser


def _add_import(commands) -> None:
    command = _command(
        commands, "import", _import,
        help="demonstrations from recordings (CSV files, ROS bags)",
        description="Read one demonstration per recording, a CSV file (a header line naming "
                    "t and the position columns) or a ROS 1/ROS 2 bag (rosbags, the ros "
                    "extra), each with its own length, rate and duration; trim the rest at "
                    "either end, smooth out noise and put them on one time grid "
                    "(tdmp.Demonstrations.from_recordings); write the demonstrations file.")
    command.add_argument("recordings", nargs="+", help="CSV files or bags, one per "
                                                       "demonstration")
    command.add_argument("--queries", required=True,
                         help="queries CSV: the i-th line is the i-th recording's query")
    command.add_argument("--out", required=True, help="demonstrations file to write (.npz)")
    command.add_argument("--topic", help="a bag's topic (PoseStamped, PointStamped, "
                                         "TransformStamped, Odometry or JointState); needed "
                                         "when the bag has several")
    command.add_argument("--columns", help="a CSV's position columns, comma-separated "
                                           "(default: every column but t)")
    command.add_argument("--samples", type=int,
                         help="samples of the shared time grid (default: the recordings' "
                              "median, within 20 to 200)")
    command.add_argument("--trim", type=float, default=0.02,
                         help="rest at either end: below this fraction of a recording's "
                              "peak speed (default %(default)s; 0 keeps everything)")
    command.add_argument("--no-smoothing", action="store_true",
                         help="keep the samples as recorded (no noise taken out)")


def _add_plot(commands) -> None:
    plot = _command(
        commands, "plot", _plot, problem=_PROBLEM_HELP,
        help="draw a problem's obstacles and demonstrations, and a model's movements",
        description="Draw a problem's obstacles and demonstrations and, with a model file, "
                    "its movements over queries, coloured by their clearance (colliding ones "
                    "red and dashed, model switching's local models by their end markers); "
                    "a 2-D query gets a panel per value of its second component, a 3-D "
                    "task 3-D axes.")
    plot.add_argument("model", nargs="?", help="model file written by `tdmp fit` (optional)")
    where_to_draw = plot.add_mutually_exclusive_group()
    where_to_draw.add_argument("--queries", help="queries CSV, one query per line, where the "
                                                 "model's movements are drawn")
    where_to_draw.add_argument("--grid", type=int, metavar="N",
                               help="a grid of N queries per query dimension over "
                                    "query_bounds (default 25 for 1-D queries, 9 for 2-D)")
    plot.add_argument("--out", required=True, help="figure to write: .png, .pdf or .svg")


def _add_experiment_and_sweep(commands) -> None:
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
            warnings.showwarning = _show_warning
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
