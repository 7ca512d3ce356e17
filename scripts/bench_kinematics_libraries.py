"""Benchmark: tdmp's own URDF kinematics and STL reader against maintained libraries.

``tdmp.SerialArm`` parses the URDF, reads the STL meshes and writes its forward kinematics
once for numpy and CasADi. This compares it, on the Franka Panda of example-robot-data, with

- adam-robotics (CasADi kinematics from a URDF, ``adam.casadi.KinDynComputations``): the tip
  pose and the collision spheres' centers (each a fixed point of its link's frame) at random
  configurations, and the time to evaluate the NLP's constraint rows (sphere centers and their
  Jacobian, one CasADi function mapped over a trajectory's samples);
- trimesh (``trimesh.load``): every collision mesh's triangles, and the time to read them all;
- Pinocchio (the reference the tests already pin both to).

Needs ``pip install "tdmp[robots]" adam-robotics trimesh``. Prints a table (markdown) for
docs/benchmarks.md; times are medians of ``--repeats`` runs, compared as ratios in one run.

Usage::

    python scripts/bench_kinematics_libraries.py [--configurations 200] [--repeats 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def median_time(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def main() -> None:
    import casadi as ca
    import trimesh
    from adam.casadi import KinDynComputations

    from tdmp.robots import panda, panda_urdf
    from tdmp.robots.urdf import chain_joints, parse_urdf, read_stl, resolve_mesh

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configurations", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    arm = panda()
    rng = np.random.default_rng(0)
    q = arm.lower + rng.random((args.configurations, arm.n_joints)) * (arm.upper - arm.lower)
    urdf = str(panda_urdf())
    adam = KinDynComputations(urdf, list(arm.joint_names))
    rows = ["| what | tdmp | library | agreement |", "|---|---|---|---|"]

    # Tip pose: adam's homogeneous transform of the tip link.
    tip = adam.forward_kinematics_fun(arm.tip_link)
    eye = np.eye(4)
    theirs = np.stack([np.array(tip(eye, qi))[:3, 3] for qi in q])
    ours = arm.forward(q)
    rows.append(f"| Panda tip position, {len(q)} configurations | SerialArm.forward | adam "
                f"forward_kinematics | max difference {np.abs(ours - theirs).max():.1e} m |")

    # Sphere centers: adam's frame of each sphere's chain link (the links that hang off the
    # chain, fingers and hand, are carried in their chain link's frame) times its offset.
    joints, _ = parse_urdf(panda_urdf())
    chain_links = [arm.base_link] + [j.child for j in chain_joints(panda_urdf(), joints,
                                                                   arm.base_link, arm.tip_link)]
    frame_links = [chain_links[f] for f in arm.sphere_frames]
    link_fk = {link: adam.forward_kinematics_fun(link) for link in set(frame_links)}
    local = arm.sphere_centers
    ours_centers = arm.sphere_positions(q)
    worst = 0.0
    for s, link in enumerate(frame_links):
        for i in range(0, len(q), max(1, len(q) // 20)):
            transform = np.array(link_fk[link](eye, q[i]))
            center = transform[:3, :3] @ local[s] + transform[:3, 3]
            worst = max(worst, float(np.abs(center - ours_centers[i, s]).max()))
    rows.append(f"| {arm.n_spheres} sphere centers | SerialArm.sphere_positions | adam link "
                f"frames x offsets | max difference {worst:.1e} m |")

    # The NLP's constraint rows: sphere centers and their Jacobian over a trajectory.
    x = ca.SX.sym("q", arm.n_joints)
    ours_expr = ca.vertcat(*[ca.vertcat(*c) for c in arm.sphere_positions_casadi(x.T)])
    ours_fun = ca.Function("ours", [x], [ours_expr, ca.jacobian(ours_expr, x)])
    theirs_expr = []
    for s, link in enumerate(frame_links):
        transform = link_fk[link](ca.SX.eye(4), x)
        theirs_expr.append(transform[:3, :3] @ ca.DM(local[s]) + transform[:3, 3])
    theirs_expr = ca.vertcat(*theirs_expr)
    theirs_fun = ca.Function("adam", [x], [theirs_expr, ca.jacobian(theirs_expr, x)])
    ours_map, theirs_map = ours_fun.map(len(q)), theirs_fun.map(len(q))
    values_ours = np.array(ours_map(q.T)[0])
    values_theirs = np.array(theirs_map(q.T)[0])
    t_ours = median_time(lambda: ours_map(q.T), args.repeats)
    t_theirs = median_time(lambda: theirs_map(q.T), args.repeats)
    rows.append(f"| constraint rows (centers + Jacobian), {len(q)} samples, CasADi SX | "
                f"{1e3 * t_ours:.2f} ms ({ours_fun.n_nodes()} nodes) | {1e3 * t_theirs:.2f} ms "
                f"({theirs_fun.n_nodes()} nodes): {t_theirs / t_ours:.1f}x | max difference "
                f"{np.abs(values_ours - values_theirs).max():.1e} m |")

    # Meshes: every collision STL, by tdmp's reader and by trimesh.
    _, collisions = parse_urdf(panda_urdf())
    paths = []
    for elements in collisions.values():
        for element in elements:
            mesh = element.find("geometry/mesh")
            if mesh is not None:
                path = resolve_mesh(mesh.get("filename"), panda_urdf(), arm.package_dirs)
                if path.suffix.lower() == ".stl":
                    paths.append(path)
    paths = sorted(set(paths))
    mismatch = 0.0
    for path in paths:
        ours_tri = read_stl(path)
        theirs_tri = np.asarray(trimesh.load(path, process=False).triangles)
        if ours_tri.shape != theirs_tri.shape:
            mismatch = np.inf
            break
        mismatch = max(mismatch, float(np.abs(ours_tri - theirs_tri).max()))
    t_read = median_time(lambda: [read_stl(p) for p in paths], args.repeats)
    t_trimesh = median_time(lambda: [trimesh.load(p, process=False).triangles for p in paths],
                            args.repeats)
    rows.append(f"| read {len(paths)} collision STLs | {1e3 * t_read:.1f} ms | trimesh "
                f"{1e3 * t_trimesh:.1f} ms: {t_trimesh / t_read:.1f}x | max difference "
                f"{mismatch:.1e} m |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
