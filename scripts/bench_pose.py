"""Benchmark: imitation error of tdmp's CartesianDMP against movement_primitives' CartesianDMP.

Both libraries imitate the same recorded-looking pose demonstrations (minimum-jerk positions
with a bump, a minimum-jerk slerp between random orientations times a wobble that vanishes at
both ends; poses (x, y, z, w, qx, qy, qz)) with the same number of weights per dimension and
the same spring and damper (K = 100, D = 20: movement_primitives' alpha_y = 20, beta_y = 5),
each with its own phase and basis placement; then each rolls out from the demonstration's
start to its goal on the demonstration's sample times. Reported per demonstration: the
largest position error (mm) and orientation error (degrees) along the path, and the
orientation error at the end.

Rows: tdmp (forcing-term fit plus one Gauss-Newton step on the path, the default), tdmp with
``path_iterations=0`` (the forcing-term fit of Ude et al. alone, what movement_primitives
does), movement_primitives 0.9.1 with its default integration step (int_dt = 1 ms, Euler) and
with int_dt = 0.1 ms (to separate its integration error from its fit).

movement_primitives (and pytransform3d) must not go into tdmp's environment; run this with a
separate one, tdmp from the source tree::

    python3 -m venv /tmp/mpvenv && /tmp/mpvenv/bin/pip install movement_primitives \\
        pytransform3d numpy scipy
    PYTHONPATH=. /tmp/mpvenv/bin/python scripts/bench_pose.py [--demos 5] [--n-basis 25]
    PYTHONPATH=. /tmp/mpvenv/bin/python scripts/bench_pose.py --scenario pose_pour

``--scenario NAME`` takes the demonstrations of a shipped pose scenario (its poses, sample
times and the DMP's n_basis) instead of drawing them.

Without movement_primitives it says so and reports tdmp's rows alone.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tdmp.pose import CartesianDMP, from_rotation_vector, orientation_angle, quaternion_product

STIFFNESS, DAMPING = 100.0, 20.0


def recorded_poses(times: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """(count, T, 7) pose demonstrations, quaternions sign-continuous (w, x, y, z)."""
    rng = np.random.default_rng(seed)
    u = (times - times[0]) / (times[-1] - times[0])
    s = u**3 * (10 - 15 * u + 6 * u**2)
    bump = np.sin(np.pi * s) ** 2
    wobble_profile = np.sin(np.pi * u) ** 2 * np.sin(3 * np.pi * u)
    demos = []
    for _ in range(count):
        start, goal = rng.normal(scale=0.3, size=3), rng.normal(scale=0.3, size=3)
        position = (start + np.outer(s, goal - start)
                    + np.outer(bump, rng.normal(scale=0.05, size=3)))
        first = from_rotation_vector(rng.normal(size=3))
        turn = from_rotation_vector(np.outer(s, rng.normal(scale=0.9, size=3)))
        wobble = from_rotation_vector(np.outer(wobble_profile, rng.normal(scale=0.15, size=3)))
        orientation = quaternion_product(wobble, quaternion_product(turn, first))
        demos.append(np.concatenate([position, orientation], axis=1))
    return np.stack(demos)


def errors(rolled: np.ndarray, demo: np.ndarray) -> tuple[float, float, float]:
    """Largest position error (mm), largest and final orientation error (degrees)."""
    position = 1e3 * float(np.linalg.norm(rolled[:, :3] - demo[:, :3], axis=1).max())
    angle = orientation_angle(rolled[:, 3:], demo[:, 3:], degrees=True)
    return position, float(angle.max()), float(angle[-1])


def tdmp_rows(times, demos, n_basis):
    rows = {}
    # warm-up: the position DMP imports scipy.signal (about a second) on first use
    CartesianDMP(n_basis=n_basis, path_iterations=0).imitate(times, demos[:1])
    for label, iterations in (("tdmp", 1), ("tdmp, forcing fit only", 0)):
        dmp = CartesianDMP(n_basis=n_basis, stiffness=STIFFNESS, damping=DAMPING,
                           path_iterations=iterations)
        started = time.perf_counter()
        weights = dmp.imitate(times, demos)
        rolled = dmp.rollout(weights, demos[:, 0], demos[:, -1], times)
        seconds = time.perf_counter() - started
        rows[label] = ([errors(r, d) for r, d in zip(rolled, demos)], seconds)
    return rows


def movement_primitives_rows(times, demos, n_basis):
    from movement_primitives.dmp import CartesianDMP as TheirDMP

    rows = {}
    dt = float(times[1] - times[0])
    for label, int_dt in (("movement_primitives", 1e-3),
                          ("movement_primitives, int_dt 0.1 ms", 1e-4)):
        started = time.perf_counter()
        results = []
        for demo in demos:
            dmp = TheirDMP(execution_time=float(times[-1] - times[0]), dt=dt,
                           n_weights_per_dim=n_basis, int_dt=int_dt,
                           alpha_y=DAMPING, beta_y=STIFFNESS / DAMPING)
            dmp.imitate(times - times[0], demo)
            dmp.configure(start_y=demo[0], goal_y=demo[-1])
            _, rolled = dmp.open_loop()
            rolled = rolled[:times.size]
            rolled[:, 3:] /= np.linalg.norm(rolled[:, 3:], axis=1, keepdims=True)
            results.append(errors(rolled, demo))
        rows[label] = (results, time.perf_counter() - started)
    return rows


def table(rows: dict, count: int) -> str:
    header = ("| library | " + " | ".join(f"demo {i}" for i in range(count))
              + " | mean | imitate + rollout, all |")
    lines = [header, "|" + "---|" * (count + 3)]
    for label, (results, seconds) in rows.items():
        cells = [f"{p:.3g} mm, {a:.3g}° ({e:.2g}°)" for p, a, e in results]
        mean = np.mean(np.array(results), axis=0)
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {mean[0]:.3g} mm, {mean[1]:.3g}° ({mean[2]:.2g}°) | "
                     f"{seconds:.2f} s |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=5)
    parser.add_argument("--n-basis", type=int, default=25)
    parser.add_argument("--samples", type=int, default=201)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--scenario", help="a shipped pose scenario's demonstrations instead")
    args = parser.parse_args()
    if args.scenario:
        import tdmp

        problem = tdmp.scenarios.load_scenario(args.scenario)["problem"]
        if not problem.is_pose:
            parser.error(f"--scenario {args.scenario}: not a pose task")
        times, demos = problem.times, problem.demos.trajectories
        args.demos, args.samples = len(demos), times.size
        args.duration, args.n_basis = float(times[-1] - times[0]), problem.dmp.n_basis
    else:
        times = np.linspace(0.0, args.duration, args.samples)
        demos = recorded_poses(times, args.demos)
    rows = tdmp_rows(times, demos, args.n_basis)
    try:
        import movement_primitives
    except ImportError:
        print("movement_primitives is NOT installed in this environment: only tdmp's rows "
              "below (install it in a separate venv, see the docstring)")
    else:
        version = getattr(movement_primitives, "__version__", "?")
        print(f"movement_primitives {version}")
        rows |= movement_primitives_rows(times, demos, args.n_basis)
    print(f"{args.demos} demonstrations, {args.samples} samples over {args.duration:g} s, "
          f"{args.n_basis} weights per dimension; each cell: largest position error, largest "
          f"orientation error along the path (final orientation error)\n")
    print(table(rows, args.demos))


if __name__ == "__main__":
    main()
