"""Results as plain files: markdown tables and JSON metrics, written atomically."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from ..util.io import atomic_write, ensure_directory

__all__ = ["markdown_table", "report_scenarios", "write_results"]


def markdown_table(results: dict, columns: Sequence[tuple[str, str, str]],
                   scenario_label: Callable[[str], str],
                   method_label: Callable[[str], str]) -> str:
    """One row per (scenario, method) of ``results[scenario][method][metric]``.

    Parameters
    ----------
    columns : sequence of (metric key, header, format string)
    scenario_label, method_label : callable
        Row labels from the keys.
    """
    header = "| scenario | method | " + " | ".join(label for _, label, _ in columns) + " |"
    lines = [header, "|" + "---|" * (len(columns) + 2)]
    for scenario, by_method in results.items():
        for method, metrics in by_method.items():
            # Strings (such as "-" or "failed") are shown as they are.
            cells = [metrics[key] if isinstance(metrics[key], str) else fmt.format(metrics[key])
                     for key, _, fmt in columns]
            lines.append(f"| {scenario_label(scenario)} | {method_label(method)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite(v) for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def write_results(out: Path, metrics: dict, table: str) -> None:
    """Write ``metrics.json`` (non-finite numbers as null) and ``table.md`` into ``out``."""
    text = json.dumps(_finite(metrics), indent=2)
    atomic_write(Path(out) / "metrics.json", lambda f: f.write(text.encode()))
    atomic_write(Path(out) / "table.md", lambda f: f.write(table.encode()))


def report_scenarios(out, names: Sequence[str],
                     evaluate: Callable[[str, Path], tuple[dict, Path]],
                     columns: Sequence[tuple[str, str, str]],
                     scenario_label: Callable[[str], str],
                     method_label: Callable[[str], str]) -> dict:
    """The run of a per-scenario experiment: ``evaluate(name, out)`` returns the scenario's
    ``{method: metrics}`` and the figure it wrote; the results of all ``names`` go to
    ``metrics.json`` and, as :func:`markdown_table`, to ``table.md`` in ``out``.

    Returns
    -------
    dict
        ``{scenario: {method: metrics}}``.
    """
    out = ensure_directory(out)
    results = {}
    for name in names:
        results[name], figure = evaluate(name, out)
        print(f"wrote {figure}", flush=True)
    table = markdown_table(results, columns, scenario_label, method_label)
    write_results(out, results, table)
    print(table)
    return results
