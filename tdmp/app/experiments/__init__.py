"""The paper's experiments, by name: ``tdmp experiment NAME --out DIR``.

Each writes ``DIR/metrics.json``, ``DIR/table.md`` (a markdown table comparing the methods)
and paper-style PNG figures. The implementations live in :mod:`.comparison` (KR, LWR,
task-oriented and model switching over dense query grids), :mod:`.regression` (KR vs LWR,
Figs. 2 and 3), :mod:`.task` (KR, LWR and task-oriented, docs/task.md), :mod:`.switching`
(model switching's task M-step vs its LWR M-step), :mod:`.refinement` (the QP against PI2,
PI^BB and PI^BB-CMA), :mod:`.panda` (the Franka Panda, whole arm, checked on its meshes),
:mod:`.pose` (a Cartesian pose task: orientations as well as positions), :mod:`.lasa` (real
recordings: the LASA handwriting demonstrations) and :mod:`.paper_terms` (the arm experiments
under the task cost the paper gives).
Every table and figure of the methods in ``docs/`` comes from one of them: ``tdmp experiment
--all --docs docs`` rebuilds them all. (The catalogue of bad inputs, ``docs/bad_inputs.md``,
is test material: ``python tests/bad_inputs.py`` rebuilds it.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...util.validation import TdmpError, exception_line

__all__ = ["DOCUMENTED", "EXPERIMENTS", "Experiment", "check_docs", "check_out",
           "run_experiment", "update_docs"]


@dataclass(frozen=True)
class Experiment:
    """One registered experiment: which module runs it, on which scenarios."""

    description: str
    module: str
    scenarios: tuple[str, ...]
    #: The page of ``docs/`` whose table (between the markers of :func:`update_docs`) and
    #: figures this experiment produces, if any.
    doc: str | None = None


EXPERIMENTS = {
    "singular": Experiment("Figs. 1, 6: singular point behind an obstacle; KR, LWR, "
                           "task-oriented, switching", "comparison", ("singular_obstacle",)),
    "boundary": Experiment("Fig. 2: KR vs LWR near the boundary of the query range",
                           "regression", ("boundary",)),
    "irregular": Experiment("Fig. 3: KR vs LWR on irregularly spaced training queries",
                            "regression", ("irregular",)),
    "regression": Experiment("Figs. 2 and 3 together: the table and figures of "
                             "docs/regression.md", "regression", ("boundary", "irregular"),
                             doc="regression.md"),
    "outlier": Experiment("Figs. 4, 5: 2-D query with an outlier demonstration; KR, LWR, "
                          "task-oriented, switching", "comparison", ("ellipse_outlier",)),
    "arm-approach": Experiment("Figs. 7, 8: two-link arm approaching task-space goals "
                               "(straight lines, extrapolation)", "comparison",
                               ("arm_approach",)),
    "arm-circles": Experiment("Figs. 9, 10: two-link arm drawing circles of a queried radius",
                              "comparison", ("arm_circles",)),
    "several-obstacles": Experiment("Fig. 11: several obstacles, 1-D goal query; KR, LWR, "
                                    "task-oriented, switching", "comparison",
                                    ("several_obstacles",)),
    "rectangle": Experiment("A turned rectangle in the plane (tdmp.Box); KR, LWR, "
                            "task-oriented, switching", "comparison", ("rectangle_wall",)),
    "point-3d": Experiment("A 3-D point task past a slanted post and a turned box; KR, LWR, "
                           "task-oriented, switching", "comparison", ("point_post",)),
    "pillar-3d": Experiment("A 3-D point past a pillar too tall to pass over (a singular "
                            "query in space); KR, LWR, task-oriented, switching", "comparison",
                            ("pillar_3d",)),
    "pose": Experiment("A Cartesian pose task (a cup tipped to pour, the goal orientation "
                       "depending on the query); KR, LWR, task-oriented, switching: the table "
                       "and figure of docs/pose.md", "pose", ("pose_pour",), doc="pose.md"),
    "task": Experiment("Figs. 4, 5 and 11: KR, LWR and task-oriented regression, with the "
                       "imitation error; the table and figures of docs/task.md", "task",
                       ("ellipse_outlier", "several_obstacles"), doc="task.md"),
    "paper-terms": Experiment("Figs. 7-10 on the paper's terms: the arm's demonstrations "
                              "with the task-space goal and low acceleration as the task "
                              "cost, the training range as the query space; every method "
                              "and the paper's forms: the table and figures of "
                              "docs/experiments.md", "paper_terms",
                              ("arm_approach", "arm_circles"), doc="experiments.md"),
    "comparison": Experiment("Figs. 1, 6-11, the rectangle and the 3-D point task: KR, LWR, "
                             "task-oriented and switching on every scenario above; the table "
                             "and figures of docs/switching.md",
                             "comparison", (), doc="switching.md"),
    "switching-m-step": Experiment("Model switching's M-step: eq. 18 task models inside EM vs "
                                   "RBF-LWR, on the paper's scenarios and a generated family",
                                   "switching", (), doc="switching.md"),
    "panda": Experiment("Franka Panda (tdmp[robots]): KR, LWR, task-oriented and switching, "
                        "whole-arm clearance checked on the collision meshes", "panda",
                        ("panda_table", "panda_shelf"), doc="robots.md"),
    "lasa": Experiment("Real recordings: six LASA handwriting shapes as recorded; KR, LWR, "
                       "task-oriented and eq. 18 as written, leave-one-out and with an "
                       "obstacle; the table and figures of docs/lasa.md", "lasa", (),
                       doc="lasa.md"),
    "refinement": Experiment("Algorithm 1 step 1: QP refinement (OSQP) vs PI2, PI^BB and "
                             "PI^BB-CMA on the paper's problems, crossing demos and a "
                             "generated family", "refinement", (),
                             doc="refinement.md"),
}

#: The experiments whose tables and figures make up ``docs/`` (``tdmp experiment --all``).
DOCUMENTED = tuple(name for name, experiment in EXPERIMENTS.items() if experiment.doc)


def check_out(out) -> None:
    """Raise now what would make an experiment's output directory ``out`` fail only after
    the run: a file where a directory must be, a directory where a result file goes."""
    out = Path(out)
    for parent in (out, *out.parents):
        if parent.exists():
            if not parent.is_dir():
                raise TdmpError(f"{out}: cannot create output directory, a file is in the way")
            break
    for result in ("metrics.json", "table.md"):
        target = out / result
        if target.exists() and not target.is_file():
            raise TdmpError(f"{target}: is not a file; the experiment writes its results there")


def run_experiment(name: str, out) -> dict:
    """Run experiment ``name``, writing its files into ``out``; returns its metrics."""
    import importlib

    if name not in EXPERIMENTS:
        raise TdmpError(f"unknown experiment {name!r}; `tdmp experiment --list` names them "
                        f"({', '.join(EXPERIMENTS)})")
    experiment = EXPERIMENTS[name]
    check_out(out)
    module = importlib.import_module(f"{__name__}.{experiment.module}")
    return module.run(Path(out), scenarios=list(experiment.scenarios) or None)


def markers(name: str) -> tuple[str, str]:
    """The lines that enclose experiment ``name``'s table in its docs page."""
    return (f"<!-- table: tdmp experiment {name} (regenerated, do not edit) -->",
            f"<!-- end of table: tdmp experiment {name} -->")


def check_docs(name: str, docs) -> tuple[Path, str, str]:
    """Experiment ``name``'s page in ``docs`` and its text before and after the table (checked
    before an experiment runs, so that a long run does not end in a bad ``--docs``)."""
    experiment = EXPERIMENTS[name]
    if experiment.doc is None:
        raise TdmpError(f"--docs: experiment {name!r} has no page in docs/ to update")
    page = Path(docs) / experiment.doc
    if not page.is_file():
        raise TdmpError(f"--docs {docs}: no {experiment.doc} there")
    try:
        text = page.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TdmpError(f"{page}: cannot read as UTF-8 text ({exception_line(exc)})") from None
    images = Path(docs) / "img"
    if images.exists() and not images.is_dir():
        raise TdmpError(f"--docs {docs}: img is a file; the figures go into the directory "
                        f"{images}")
    begin, end = markers(name)
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise TdmpError(f"{page}: expected one pair of lines {begin!r} ... {end!r}")
    head, rest = text.split(begin)
    return page, head, rest.split(end)[1]


def update_docs(name: str, out, docs, since: float | None = None) -> list[Path]:
    """Put what experiment ``name`` wrote into ``out`` into the documentation in ``docs``.

    The table (``out/table.md``) replaces what stands between :func:`markers` in
    ``docs/<page>``, and every figure ``out/*.png`` (written at or after the time ``since``,
    when given: not a stale figure of an earlier run) is copied to ``docs/img/``. Returns
    the files written.
    """
    import shutil

    from ...util.io import atomic_write

    page, head, tail = check_docs(name, docs)
    out, docs = Path(out), Path(docs)
    begin, end = markers(name)
    table = (out / "table.md").read_text()
    updated = f"{head}{begin}\n{table.strip()}\n{end}{tail}"
    written = []
    images = docs / "img"
    images.mkdir(exist_ok=True)
    figures = [figure for figure in sorted(out.glob("*.png"))
               if since is None or figure.stat().st_mtime >= since]
    for figure in figures:   # all checked before any is replaced
        target = images / figure.name
        if target.exists() and not target.is_file():
            raise TdmpError(f"{target}: is not a file; the figure {figure.name} goes there")
    for figure in figures:
        try:
            shutil.copyfile(figure, images / figure.name)
        except OSError as exc:
            raise TdmpError(f"{images / figure.name}: cannot write ({exc.strerror or exc})"
                            ) from None
        written.append(images / figure.name)
    atomic_write(page, lambda handle: handle.write(updated.encode()))
    return [page, *written]
