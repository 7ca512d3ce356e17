"""``tdmp plot`` and :func:`tdmp.plotting.plot_problem`: a figure for every kind of problem,
what it marks, and its files."""

import matplotlib
import numpy as np
import pytest
from helpers import needs_robots

import tdmp
from tdmp.app.cli import main

matplotlib.use("Agg")
import matplotlib.image as mimage  # noqa: E402


def fit(tmp_path, problem: str, method: str):
    model = tmp_path / f"{problem}-{method}.npz"
    assert main(["fit", problem, "--method", method, "--quiet", "--out", str(model)]) == 0
    return model


def collisions(problem: str, model, grid: int) -> tuple[int, int]:
    """The colliding and too-close movements over the plot's grid, by generate itself."""
    from tdmp.util.grid import query_grid

    problem = tdmp.load_problem(tdmp.scenarios.scenario_path(problem))
    queries = query_grid(problem.task.query_bounds, grid)
    clearance = tdmp.load_model(model).generate(queries, problem=problem).min_clearance
    return int(np.sum(clearance < 0)), int(np.sum(clearance < problem.task.clearance))


@pytest.mark.parametrize("problem, method, grid", [
    ("singular_obstacle", "lwr", 21),     # planar, colliding movements
    ("ellipse_outlier", "lwr", 5),        # 2-D query: panels, obstacles that vary
    ("arm_approach", "kr", 5),            # a planar arm
    ("point_post", "kr", 4),              # a point in 3-D
    ("pose_pour", "lwr", 3),              # a pose: positions, and the orientation drawn
    pytest.param("panda_table", "kr", 2, marks=needs_robots),   # the Panda in 3-D
])
def test_plot_writes_a_figure_of_every_kind_of_problem(tmp_path, capsys, problem, method,
                                                       grid):
    model = fit(tmp_path, problem, method)
    capsys.readouterr()
    out = tmp_path / f"{problem}.png"
    assert main(["plot", problem, str(model), "--grid", str(grid), "--out", str(out)]) == 0
    image = mimage.imread(out)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    line = capsys.readouterr().out.strip()
    assert line.endswith(f"wrote {out}") and len(line.splitlines()) == 1
    collide, close = collisions(problem, model, grid)
    if problem != "arm_approach":   # it has no obstacles to count
        assert f": {close} come within the clearance" in line
        assert f", {collide} of these collide" in line
    if problem == "singular_obstacle":
        assert collide > 0          # LWR drives through the obstacle near q = 0


def test_plot_of_demonstrations_alone_in_every_format(tmp_path, capsys):
    starts = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}
    for suffix, start in starts.items():
        out = tmp_path / f"demos{suffix}"
        assert main(["plot", "singular_obstacle", "--out", str(out)]) == 0
        assert out.read_bytes()[:len(start)] == start
    assert "plotted 12 demonstrations; wrote" in capsys.readouterr().out
    assert mimage.imread(tmp_path / "demos.png").size > 0


def _lines(ax):
    return [line for line in ax.get_lines() if len(line.get_xdata()) > 2]


def test_collisions_are_red_and_dashed_and_local_models_have_their_markers(tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba
    from tdmp.plotting import MODEL_MARKERS, plot_problem

    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("singular_obstacle"))
    queries = np.linspace(-5.0, 5.0, 41)[:, None]
    lwr = tdmp.RBFRegression().fit(problem)
    fig, summary = plot_problem(problem, lwr, queries)
    ax = fig.axes[0]
    red_dashed = [line for line in _lines(ax) if line.get_linestyle() == "--"
                  and to_rgba(line.get_color()) == to_rgba("tab:red")]
    expected = int(np.sum(lwr.generate(queries).min_clearance < 0))
    assert len(red_dashed) == expected == summary["collisions"] > 0
    assert any("colliding" in text.get_text() for text in ax.get_legend().get_texts())
    plt.close(fig)

    switching = tdmp.ModelSwitching().fit(problem)
    fig, _ = plot_problem(problem, switching, queries)
    markers = {line.get_marker() for line in fig.axes[0].get_lines()
               if len(line.get_xdata()) == 1}
    index = switching.model_index(queries)
    assert markers == {MODEL_MARKERS[m] for m in np.unique(index)} and len(markers) == 2
    plt.close(fig)


def test_a_2d_query_gets_a_panel_per_value_of_its_second_component():
    import matplotlib.pyplot as plt
    from tdmp.plotting import plot_problem

    problem = tdmp.load_problem(tdmp.scenarios.scenario_path("ellipse_outlier"))
    queries = np.array([(x, w) for w in (7.0, 9.0, 11.0) for x in (12.0, 16.0, 20.0)])
    fig, summary = plot_problem(problem, tdmp.KernelRegression().fit(problem), queries)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert summary["panels"] == len(panels) == 3 and summary["drawn"] == 9
    for ax, width in zip(panels, (7.0, 9.0, 11.0)):
        assert ax.get_title() == f"q1 = {width:g}"
        # the obstacle drawn is the one at this panel's half-width
        (ellipse,) = ax.patches
        assert ellipse.width == pytest.approx(2 * width)
        # five demonstrations at this half-width, three movements
        assert len(_lines(ax)) == 5 + 3
    plt.close(fig)


def test_plot_refuses_what_it_cannot_draw_and_writes_nothing(tmp_path, capsys):
    model = fit(tmp_path, "boundary", "kr")
    capsys.readouterr()
    for argv in (["plot", "boundary", str(model), "--out", str(tmp_path / "fig.jpg")],
                 ["plot", "boundary", "--grid", "5", "--out", str(tmp_path / "fig.png")],
                 ["plot", "ellipse_outlier", str(model), "--out", str(tmp_path / "fig.png")]):
        assert main(argv) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [model.name]
    from tdmp.plotting import plot_problem

    with pytest.raises(tdmp.TdmpError, match="plot_problem: expected a tdmp.Problem"):
        plot_problem("boundary")
    with pytest.raises(tdmp.TdmpError, match="a model needs queries"):
        plot_problem(tdmp.load_problem(tdmp.scenarios.scenario_path("boundary")),
                     tdmp.load_model(model))
