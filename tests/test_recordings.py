"""Demonstrations from recordings as they come (issue 41): own lengths, rates, durations,
irregular steps, repeated samples, rest at the ends, noise; CSV files and ROS bags through
``tdmp import``; bad recordings get one line each."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tdmp
from tdmp.app.cli import main
from tdmp.problem.recordings import read_csv_recording, resample_recordings


def _recording(duration, rate, rest=0.3, noise=0.0, seed=0, scale=1.0):
    """A minimum-jerk stroke along a bent path, with rest before and after it."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 2 * rest, 1.0 / rate) + 5.0
    u = np.clip((t - t[0] - rest) / duration, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    path = np.stack([scale * s, np.sin(np.pi * s), 0.3 * s], axis=1)
    return t, path + rng.normal(scale=noise, size=path.shape)


def _truth(points=2001):
    s = np.linspace(0.0, 1.0, points)
    return np.stack([s, np.sin(np.pi * s), 0.3 * s], axis=1)


def _distance_to_path(points, path):
    return np.min(np.linalg.norm(points[:, None] - path[None], axis=2), axis=1)


def test_recordings_of_their_own_lengths_rates_and_durations_share_one_time_grid():
    recordings = [_recording(2.0, 100), _recording(3.1, 100, seed=1), _recording(1.6, 60)]
    times = [t for t, _ in recordings]
    paths = [p for _, p in recordings]
    demos = tdmp.Demonstrations.from_recordings([[0.0], [1.0], [2.0]], paths, times)
    assert demos.trajectories.shape[:2] == (3, demos.times.size)
    assert 20 <= demos.times.size <= 200
    # the rest is trimmed: every demonstration starts and ends where its stroke does, and
    # its duration is about the stroke's (the speed is below 2 % of its peak near the ends)
    np.testing.assert_allclose(demos.trajectories[:, 0], 0.0, atol=2e-3)
    np.testing.assert_allclose(demos.trajectories[:, -1], [[1.0, 0.0, 0.3]] * 3, atol=2e-3)
    np.testing.assert_allclose(demos.durations, [2.0, 3.1, 1.6], rtol=0.12)
    assert demos.times[-1] == pytest.approx(np.median(demos.durations))
    # on the stroke's path throughout (independently: its closed form sampled densely)
    truth = _truth()
    for path in demos.trajectories:
        assert _distance_to_path(path, truth).max() < 2e-3
    # the same normalised time: the halfway sample is the stroke's halfway point
    middle = demos.trajectories[:, demos.times.size // 2]
    np.testing.assert_allclose(middle[:, 1], 1.0, atol=0.02)


def test_irregular_steps_repeated_and_dropped_samples():
    t, path = _recording(2.0, 100)
    rng = np.random.default_rng(3)
    keep = np.sort(rng.choice(len(t), size=len(t) // 2, replace=False))   # dropped
    t, path = t[keep], path[keep]
    t = t + rng.uniform(-2e-3, 2e-3, size=len(t))                          # jittered
    t = np.sort(t)
    t = np.insert(t, 10, t[10])                                            # repeated
    path = np.insert(path, 10, path[10], axis=0)
    demos = tdmp.Demonstrations.from_recordings([[0.0]], [path], [t])
    assert _distance_to_path(demos.trajectories[0], _truth()).max() < 3e-3


def test_noise_is_smoothed_and_clean_recordings_are_kept():
    t, clean = _recording(2.0, 100)
    _, noisy = _recording(2.0, 100, noise=0.01, seed=4)
    truth = _truth()
    smoothed = tdmp.Demonstrations.from_recordings([[0.0]], [noisy], [t]).trajectories[0]
    raw = tdmp.Demonstrations.from_recordings([[0.0]], [noisy], [t],
                                              smoothing=None).trajectories[0]
    assert _distance_to_path(smoothed, truth).mean() < 0.5 * _distance_to_path(raw,
                                                                                  truth).mean()
    # second differences: the noise is gone from the smoothed one
    assert np.abs(np.diff(smoothed, 2, axis=0)).max() < 0.2 * np.abs(np.diff(raw, 2,
                                                                             axis=0)).max()
    kept = tdmp.Demonstrations.from_recordings([[0.0]], [clean], [t], trim=0.0)
    # no trimming, no visible smoothing of a clean stroke: its ends as recorded
    np.testing.assert_allclose(kept.trajectories[0, [0, -1]], clean[[0, -1]], atol=1e-6)
    assert kept.durations[0] == pytest.approx(t[-1] - t[0])


@pytest.mark.parametrize("rate", [50, 1000, 2000])
def test_noisy_rest_is_trimmed_at_any_rate_with_or_without_smoothing(rate):
    # half a second of noisy rest at each end (0.5 mm white noise): the motion found is the
    # stroke's (speed above 2 % of its peak), whatever the rate and whether or not the output
    # is smoothed
    recordings = [_recording(2.0 + 0.4 * i, rate, rest=0.5, noise=5e-4, seed=10 + i)
                  for i in range(2)]
    paths, times = [p for _, p in recordings], [t for t, _ in recordings]
    # the stroke's speed in closed form, densely: ds/du = 30u^2(1-u)^2 along the bent path
    u = np.linspace(0.0, 1.0, 200001)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    tangent = np.stack([np.ones_like(s), np.pi * np.cos(np.pi * s), np.full_like(s, 0.3)])
    speed = 30 * u**2 * (1 - u)**2 * np.linalg.norm(tangent, axis=0)
    fast = u[speed > 0.02 * speed.max()]
    kept = fast[-1] - fast[0]
    truth = _truth(40001)        # 0.06 mm apart
    for smoothing in ("auto", None):
        demos = tdmp.Demonstrations.from_recordings([[0.0], [1.0]], paths, times,
                                                    smoothing=smoothing)
        np.testing.assert_allclose(demos.durations, kept * np.array([2.0, 2.4]), rtol=0.05)
        for path in demos.trajectories:
            assert _distance_to_path(path[[0, -1]], truth).max() < 3e-3
            np.testing.assert_allclose(path[0], 0.0, atol=3e-3)
            np.testing.assert_allclose(path[-1], [1.0, 0.0, 0.3], atol=3e-3)
        if smoothing == "auto":
            # the noise is taken out: closer to the stroke than the noise itself
            assert max(_distance_to_path(p, truth).mean() for p in demos.trajectories) < 3e-4


@pytest.mark.parametrize("case, message", [
    ("backwards", r"recordings\[0\]: time goes backwards at sample 5 \(counting from 0; "
                  r"5\.03 s after 5\.04 s\)"),
    ("nan", r"recordings\[0\]: sample 7 \(counting from 0\) is not a finite number \(a "
            r"position is \[ 0\. nan"),
    ("one", r"recordings\[0\]: a recording of 1 sample; it needs two or more"),
    ("dims", r"recordings: recordings of different dimensions \[2, 3\]"),
    ("count", r"recordings: 2 recordings but 1 time vectors"),
])
def test_bad_recordings_get_one_line(case, message):
    t, path = _recording(2.0, 100)
    trajectories, times = [path], [t]
    if case == "backwards":
        t = t.copy()
        t[5] = t[4] - 0.01
        times = [t]
    elif case == "nan":
        path = path.copy()
        path[7, 1] = np.nan
        trajectories = [path]
    elif case == "one":
        trajectories, times = [path[:1]], [t[:1]]
    elif case == "dims":
        trajectories, times = [path, path[:, :2]], [t, t]
    elif case == "count":
        trajectories = [path, path]
    with pytest.raises(tdmp.TdmpError, match=message):
        resample_recordings(trajectories, times)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(2, 60), st.floats(0.05, 10.0), st.integers(1, 4),
                          st.integers(0, 3)), min_size=1, max_size=4))
def test_any_valid_recordings_give_demonstrations_or_one_line(specs):
    """Random lengths, durations, dimensions and repeated stamps: either valid
    demonstrations (finite, on one grid) or a TdmpError; never another exception."""
    rng = np.random.default_rng(len(specs))
    trajectories, times = [], []
    for n, duration, dim, repeats in specs:
        t = np.sort(rng.uniform(0.0, duration, size=n))
        if repeats and n > 3:
            t[1:1 + repeats] = t[1]
        trajectories.append(rng.normal(size=(n, dim)))
        times.append(t)
    try:
        demos = tdmp.Demonstrations.from_recordings(np.zeros((len(specs), 1)), trajectories,
                                                    times)
    except tdmp.TdmpError as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(demos.trajectories)) and demos.trajectories.shape[0] == len(specs)


def _write_csv(path, t, positions, header="t,x,y,z"):
    lines = ["# a recording, comments allowed", header]
    lines += [",".join(f"{v:.9g}" for v in (ti, *p)) for ti, p in zip(t, positions)]
    path.write_text("\n".join(lines) + "\n")


def _fit_imported(out, tmp_path, queries):
    demos = tdmp.Demonstrations.load(out)
    task = tdmp.Task(start=lambda q: demos.trajectories[int(round(q[0])), 0],
                     goal=lambda q: demos.trajectories[int(round(q[0])), -1],
                     obstacles=[tdmp.Sphere((0.5, 1.6, 0.15), 0.2)],
                     query_bounds=[(0.0, float(len(queries) - 1))], clearance=0.02)
    problem = tdmp.Problem(tdmp.DMP(n_basis=15), task, demos)
    model = tdmp.TaskOrientedRegression().fit(problem)
    assert model.verified_
    generated = model.generate(demos.queries)
    assert np.all(generated.min_clearance >= 0.02)
    return demos


def test_import_a_csv_folder_and_fit_it(tmp_path):
    files = []
    for i, (duration, rate) in enumerate([(2.0, 100), (2.7, 120), (1.8, 50)]):
        t, path = _recording(duration, rate, noise=0.002, seed=i, scale=1.0 + 0.1 * i)
        files.append(tmp_path / f"demo{i}.csv")
        _write_csv(files[-1], t, path)
    queries = tmp_path / "queries.csv"
    queries.write_text("0\n1\n2\n")
    out = tmp_path / "demos.npz"
    assert main(["import", *map(str, files), "--queries", str(queries), "--out",
                 str(out)]) == 0
    demos = _fit_imported(out, tmp_path, [0, 1, 2])
    # sensor noise near rest keeps a little of it (the spline's speed there)
    np.testing.assert_allclose(demos.durations, [2.0, 2.7, 1.8], rtol=0.15)


def _write_ros2_bag(path, t, positions, topic="/hand"):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    kind = "geometry_msgs/msg/PoseStamped"
    with Writer(path, version=9) as writer:
        connection = writer.add_connection(topic, kind, typestore=store)
        other = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for ti, p in zip(t, positions):
            nanoseconds = int(round(ti * 1e9))
            stamp = types["builtin_interfaces/msg/Time"](sec=nanoseconds // 10**9,
                                                         nanosec=nanoseconds % 10**9)
            message = types[kind](
                header=types["std_msgs/msg/Header"](stamp=stamp, frame_id="base"),
                pose=types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                     w=1.0)))
            writer.write(connection, nanoseconds, store.serialize_cdr(message, kind))
        text = types["std_msgs/msg/String"](data="hello")
        writer.write(other, int(t[0] * 1e9), store.serialize_cdr(text, "std_msgs/msg/String"))


def test_import_ros2_bags_and_fit_them(tmp_path, capsys):
    pytest.importorskip("rosbags")
    bags = []
    for i, (duration, rate) in enumerate([(2.0, 100), (2.4, 90)]):
        t, path = _recording(duration, rate, noise=0.002, seed=i, scale=1.0 + 0.2 * i)
        bags.append(tmp_path / f"take{i}")
        _write_ros2_bag(bags[-1], t, path)
    queries = tmp_path / "queries.csv"
    queries.write_text("0\n1\n")
    out = tmp_path / "demos.npz"
    assert main(["import", *map(str, bags), "--queries", str(queries), "--out", str(out)]) == 0
    assert "imported 2 recordings (x, y, z)" in capsys.readouterr().out
    demos = _fit_imported(out, tmp_path, [0, 1])
    np.testing.assert_allclose(demos.durations, [2.0, 2.4], rtol=0.15)
    # a topic that is not there: one line naming the topics there are
    assert main(["import", str(bags[0]), "--queries", str(tmp_path / "one.csv"), "--out",
                 str(tmp_path / "x.npz"), "--topic", "/missing"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert "no topic '/missing' (topics: /chatter (std_msgs/msg/String), /hand " \
           "(geometry_msgs/msg/PoseStamped))" in error
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("edit, message", [
    (lambda lines: lines[:2] + ["1.0,0,0,0", "0.5,0,0,0"] + lines[4:],
     r"bad\.csv:4: time goes backwards \(0\.5 s after 1 s on line 3\)"),
    (lambda lines: lines[:3] + ["5.02,nan,0,0"] + lines[4:], r"bad\.csv:4: not a finite number"),
    (lambda lines: lines[:3], r"a recording of 1 sample"),
    (lambda lines: lines[:1] + ["x,y,z"] + lines[2:], r"names no time column"),
    (lambda lines: lines[:3] + ["5.02,abc,0,0"] + lines[4:], r":4: 'abc' is not a number"),
])
def test_bad_csv_recordings_get_one_line(tmp_path, capsys, edit, message):
    t, path = _recording(1.0, 50)
    good = tmp_path / "good.csv"
    _write_csv(good, t, path)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(edit(good.read_text().splitlines())) + "\n")
    (tmp_path / "q.csv").write_text("0\n1\n")
    code = main(["import", str(good), str(bad), "--queries", str(tmp_path / "q.csv"), "--out",
                 str(tmp_path / "out.npz")])
    error = capsys.readouterr().err
    assert code == 2 and error.count("\n") == 1
    assert "bad" in error and __import__("re").search(message, error), error
    assert not (tmp_path / "out.npz").exists()


def test_csv_columns_are_chosen_by_name(tmp_path):
    t, path = _recording(1.0, 50)
    file = tmp_path / "r.csv"
    _write_csv(file, t, path, header="time,x,y,z")
    times, positions, names = read_csv_recording(file, columns=["z", "x"])
    np.testing.assert_allclose(positions, path[:, [2, 0]], atol=1e-8)
    assert names == ["z", "x"] and times[0] == pytest.approx(t[0])


def test_durations_survive_a_save_and_load(tmp_path):
    recordings = [_recording(2.0, 100), _recording(3.0, 80, seed=2)]
    demos = tdmp.Demonstrations.from_recordings([[0.0], [1.0]], [p for _, p in recordings],
                                                [t for t, _ in recordings])
    loaded = tdmp.Demonstrations.load(demos.save(tmp_path / "d.npz"))
    np.testing.assert_array_equal(loaded.durations, demos.durations)
    np.testing.assert_array_equal(loaded.trajectories, demos.trajectories)


def _lasa(shape="Angle"):
    from tdmp.app.experiments.lasa import load_recordings, shape_problem

    positions, times = load_recordings(shape)
    demos = tdmp.Demonstrations.from_recordings([p[0] for p in positions], positions, times)
    return demos, shape_problem


def test_the_task_fit_imitates_recorded_handwriting_as_lwr_does():
    """LASA "Angle" (a human's strokes, not of minimum acceleration), no obstacle: with the
    default relative effort the task fit reproduces its training demonstrations and its
    left-out ones within 0.5 % of the path of LWR's; eq. 18 as written flattens them."""
    demos, shape_problem = _lasa()
    problem = shape_problem(demos)

    def errors(model):
        generated = model.generate(demos.queries).trajectories
        lengths = np.linalg.norm(np.diff(demos.trajectories, axis=1), axis=2).sum(axis=1)
        return np.linalg.norm(generated - demos.trajectories, axis=2).mean(axis=1) / lengths

    lwr = errors(tdmp.RBFRegression().fit(problem))
    task = errors(tdmp.TaskOrientedRegression().fit(problem))
    paper = errors(tdmp.TaskOrientedRegression(effort="absolute").fit(problem))
    assert np.all(task <= lwr + 0.005)
    assert paper.max() > lwr.max() + 0.02
    left_out = []
    for i in (0, 3):
        keep = [j for j in range(demos.n_demos) if j != i]
        for estimator in (tdmp.RBFRegression(), tdmp.TaskOrientedRegression()):
            model = estimator.fit(shape_problem(demos, keep))
            with tdmp.regression.base.extrapolation_expected():
                path = model.generate(demos.queries[[i]]).trajectories[0]
            left_out.append(np.linalg.norm(path - demos.trajectories[i], axis=1).mean())
    lwr_loo, task_loo = left_out[0::2], left_out[1::2]
    assert np.all(np.asarray(task_loo) <= 1.1 * np.asarray(lwr_loo) + 1e-9)


def test_recorded_handwriting_past_an_obstacle_keeps_the_clearance_over_the_query_box():
    from tdmp.app.experiments.lasa import shortcut_obstacle

    demos, shape_problem = _lasa("Sine")
    circle, clearance = shortcut_obstacle(demos)
    problem = shape_problem(demos, obstacles=[circle], clearance=clearance)
    model = tdmp.TaskOrientedRegression().fit(problem)
    grid = tdmp.util.grid.query_grid(problem.task.query_bounds, 7)
    generated = model.generate(grid)
    assert np.all(generated.min_clearance >= clearance)
    # independently: each segment's distance to the circle, in closed form
    from helpers import segment_circle_clearance

    assert np.all(segment_circle_clearance(generated.trajectories, circle.center, circle.radius)
                  >= clearance - 1e-9)
