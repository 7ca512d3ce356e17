"""Model switching with the task M-step (eq. 18 inside EM) against the LWR M-step.

For the paper's scenarios with obstacles or task-space goals (singular point, outlier, the
two arm scenarios, several obstacles) and for a generated family of one-sided problems (one
model exists by construction) and two-sided ones (a singular query in the middle: two models
needed), each M-step of :class:`tdmp.ModelSwitching` is fitted and checked on a dense grid of
queries that the fit's own verification did not use: collisions and queries below the
clearance, models and outliers found, EM rounds, the NLP solves and IPOPT iterations inside
EM, and the fit time. Writes ``metrics.json``, ``table.md`` and ``switching_m_step.png``
(fit time and models found per family problem).

Usage::

    tdmp experiment switching-m-step [--out DIR]
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

import tdmp
from tdmp.app.plotting import save_figure
from tdmp.app.reporting import markdown_table, write_results
from tdmp.problem.families import problem_family
from tdmp.util.grid import query_grid
from tdmp.util.io import ensure_directory

from .comparison import SCENARIOS, scenario_grid

M_STEPS = {"task": "task M-step (eq. 18)", "lwr": "LWR M-step (eq. 26)"}
#: The generated family: (sides, problems, first seed). Seeds start far from the ones the
#: tests use, so the family is held out from anything the settings were chosen on.
FAMILY = (("one", 12, 5000), ("two", 6, 6000))
COLUMNS = [("problems", "problems", "{:d}"), ("fitted", "fitted", "{:d}"),
           ("collisions", "grid collisions", "{:d}"),
           ("below_clearance", "grid queries below clearance", "{:d}"),
           ("models", "models", "{}"), ("outliers", "outliers", "{}"),
           ("em_rounds", "EM rounds", "{}"), ("nlp_solves", "NLP solves in EM", "{}"),
           ("ipopt_iterations", "IPOPT iterations in EM", "{}"),
           ("fit_seconds", "fit s", "{}")]


def family_grid(problem) -> np.ndarray:
    """301 queries over a 1-D domain, 31 x 31 over a 2-D one (not the fits' own grids)."""
    return query_grid(problem.task.query_bounds, 301 if problem.task.query_dim == 1 else 31)


def fit_and_check(problem, grid, m_step: str) -> dict:
    """Fit ``ModelSwitching(m_step=...)`` and measure it on ``grid`` (one problem)."""
    started = time.perf_counter()
    try:
        model = tdmp.ModelSwitching(m_step=m_step).fit(problem)
    except tdmp.TdmpError as exc:
        return {"ok": False, "fit_seconds": time.perf_counter() - started, "error": str(exc)}
    seconds = time.perf_counter() - started
    generated = model.generate(grid)
    clearance = generated.min_clearance
    history = model.em_history_
    return {"ok": True, "fit_seconds": seconds,
            "collisions": int(np.sum(clearance < 0)),
            "below_clearance": int(np.sum(clearance < problem.task.clearance)),
            "min_clearance": float(clearance.min()),
            "models": len(model.models_), "outliers": model.outliers_.tolist(),
            "em_rounds": len(history),
            "nlp_solves": int(sum(r["nlp_solves"] for r in history)),
            "ipopt_iterations": int(sum(r["ipopt_iterations"] for r in history)),
            "lwr_fallbacks": int(sum(r.get("lwr_fallbacks", 0) for r in history)),
            "summary": model.summary()}


def scenario_row(record: dict) -> dict:
    if not record["ok"]:
        return {key: "-" for key, _, _ in COLUMNS} | {"problems": 1, "fitted": 0,
                                                     "fit_seconds": f"{record['fit_seconds']:.2f}"}
    return {"problems": 1, "fitted": 1, "collisions": record["collisions"],
            "below_clearance": record["below_clearance"], "models": str(record["models"]),
            "outliers": str(record["outliers"]), "em_rounds": str(record["em_rounds"]),
            "nlp_solves": str(record["nlp_solves"]),
            "ipopt_iterations": str(record["ipopt_iterations"]),
            "fit_seconds": f"{record['fit_seconds']:.2f}"}


def family_row(records: list[dict]) -> dict:
    """One row for a family: totals, model counts ("k models: n problems"), time spread."""
    ok = [r for r in records if r["ok"]]
    seconds = np.array([r["fit_seconds"] for r in records])
    counts = np.bincount([r["models"] for r in ok]) if ok else np.zeros(1, dtype=int)

    def spread(key):
        values = [r[key] for r in ok] or [0]
        return f"{np.median(values):.0f} / {max(values)}"

    return {"problems": len(records), "fitted": len(ok),
            "collisions": sum(r["collisions"] for r in ok),
            "below_clearance": sum(r["below_clearance"] for r in ok),
            "models": ", ".join(f"{k}: {c}" for k, c in enumerate(counts) if c),
            "outliers": str(sum(len(r["outliers"]) for r in ok)),
            "em_rounds": spread("em_rounds"), "nlp_solves": spread("nlp_solves"),
            "ipopt_iterations": spread("ipopt_iterations"),
            "fit_seconds": f"{np.median(seconds):.2f} / {seconds.max():.2f}"}


def figure(family: dict, out: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for sides, marker in (("one", "o"), ("two", "s")):
        for m_step, color in (("task", "tab:red"), ("lwr", "tab:orange")):
            records = family[sides][m_step]
            x = np.arange(len(records))
            axes[0].scatter(x, [r["fit_seconds"] for r in records], marker=marker,
                            color=color, label=f"{sides}-sided, {M_STEPS[m_step]}")
            axes[1].scatter(x + (0.15 if m_step == "lwr" else 0.0),
                            [r["models"] if r["ok"] else 0 for r in records], marker=marker,
                            color=color, label=f"{sides}-sided, {M_STEPS[m_step]}")
    axes[0].set(xlabel="family problem", ylabel="fit time [s]", yscale="log",
                title="model switching fit time")
    axes[1].set(xlabel="family problem", ylabel="models found (0: fit failed)",
                title="models (one-sided: 1 exists; two-sided: 2 needed)")
    axes[1].yaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes:
        ax.legend(fontsize=7)
    return save_figure(fig, out / "switching_m_step.png")


def run(out, scenarios=None) -> dict:
    """Both M-steps on ``scenarios`` (default: those with obstacles or task-space goals)
    and on the generated family; writes metrics.json, table.md and the figure."""
    out = ensure_directory(out)
    results, rows = {}, {}
    for name in scenarios or list(SCENARIOS):
        problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
        grid = scenario_grid(name, problem)
        results[name], rows[name] = {}, {}
        for m_step in M_STEPS:
            record = fit_and_check(problem, grid, m_step)
            results[name][m_step] = record
            rows[name][m_step] = scenario_row(record)
            print(f"{name}, {m_step} M-step: {record.get('summary', record.get('error'))}",
                  flush=True)
    family = {}
    for sides, n, seed in FAMILY:
        family[sides] = {m_step: [] for m_step in M_STEPS}
        items = problem_family(n, random_state=seed, sides=sides)
        for item in items:
            grid = family_grid(item.problem)
            for m_step in M_STEPS:
                record = fit_and_check(item.problem, grid, m_step) | {"name": item.name}
                family[sides][m_step].append(record)
                print(f"{item.name}, {m_step} M-step: {record['fit_seconds']:.2f} s, "
                      f"{record.get('models', 'failed')} model(s)", flush=True)
        label = f"family_{sides}"
        rows[label] = {m_step: family_row(family[sides][m_step]) for m_step in M_STEPS}
        results[label] = family[sides]
    print(f"wrote {figure(family, out)}", flush=True)

    def scenario_label(name):
        if name.startswith("family_"):
            sides = name[len("family_"):]
            first = dict((s, seed) for s, _, seed in FAMILY)[sides]
            return f"generated {sides}-sided family (seeds {first}+)"
        return f"{name} ({SCENARIOS[name][0]})"

    table = markdown_table(rows, COLUMNS, scenario_label, lambda m: M_STEPS[m])
    write_results(out, results, table)
    print(table)
    return results
