"""A serial arm read from a URDF: the chain from a base link to a tip link (its constant
transforms, movable joints and limits, frozen joints off the chain) and the sphere model of
every link attached to it, checked, as tdmp.SerialArm's constructor arguments.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..util.validation import TdmpError, as_float_array, as_number, as_path, check_positive
from .chain_algebra import constant_transform
from .spheres import fit_link_spheres, spheres_for
from .urdf import attachment, chain_joints, collision_triangles, parse_urdf

__all__ = ["read_arm"]


# ----------------------------------------------------------------------------- the arm
def _checked_settings(base_link, tip_link, package_dirs, frozen, spheres_per_link,
                      sphere_width, max_spheres) -> tuple:
    """SerialArm.from_urdf's settings, checked and normalised."""
    for name, value in (("base_link", base_link), ("tip_link", tip_link)):
        if not isinstance(value, str):
            raise TdmpError(f"SerialArm {name}: expected a link name, got {value!r}")
    if isinstance(package_dirs, (str, Path)):
        package_dirs = [package_dirs]
    package_dirs = [as_path(d, "SerialArm package_dirs") for d in (package_dirs or ())]
    sphere_width = check_positive(sphere_width, "SerialArm sphere_width", allow_zero=True)
    max_spheres = (8 if max_spheres is None else
                   check_positive(max_spheres, "SerialArm max_spheres", integer=True))
    if spheres_per_link is not None and not isinstance(spheres_per_link, dict):
        raise TdmpError(f"SerialArm spheres_per_link: expected a dict of link name -> "
                        f"count, got {type(spheres_per_link).__name__}")
    spheres_per_link = {name: check_positive(count, f"SerialArm spheres_per_link[{name!r}]",
                                             integer=True)
                        for name, count in (spheres_per_link or {}).items()}
    if frozen is not None and not isinstance(frozen, dict):
        raise TdmpError(f"SerialArm frozen: expected a dict of joint name -> value, got "
                        f"{type(frozen).__name__}")
    frozen = {name: as_number(value, f"SerialArm frozen[{name!r}]")
              for name, value in (frozen or {}).items()}
    return package_dirs, frozen, spheres_per_link, sphere_width, max_spheres


def _chain_steps(path: Path, chain: list, frozen: dict, base_link: str, tip_link: str):
    """The chain's constant transforms with their joints, and the movable joints' names and
    limits."""
    steps, names, lower, upper = [], [], [], []
    for joint in chain:
        movable = joint.kind != "fixed"
        if joint.mimic:
            raise TdmpError(f"{path}: joint {joint.name!r} of the chain mimics another "
                            f"joint; coupled joints are not supported")
        if joint.name in frozen:
            raise TdmpError(f"{path}: frozen names {joint.name!r}, a joint of the chain "
                            f"from {base_link!r} to {tip_link!r} (it is a DMP dimension)")
        steps.append((*constant_transform(joint.rotation, joint.translation),
                      joint if movable else None))
        if movable:
            names.append(joint.name)
            lower.append(joint.lower)
            upper.append(joint.upper)
    if not names:
        raise TdmpError(f"{path}: the chain from {base_link!r} to {tip_link!r} has no "
                        f"movable joint")
    return steps, names, lower, upper


def _checked_home(home, names, lower, upper) -> np.ndarray:
    """The reference configuration: given, or the middle of the limits (0 if unbounded)."""
    bounded = np.isfinite(lower) & np.isfinite(upper)
    if home is None:
        home = np.where(bounded, (np.where(bounded, lower, 0) + np.where(bounded, upper, 0))
                        / 2, 0.0)
    home = as_float_array(home, "SerialArm home", shape=(len(names),))
    outside = (home < lower) | (home > upper)
    if np.any(outside):
        j = int(np.argmax(outside))
        raise TdmpError(f"SerialArm home: {names[j]} = {home[j]:g} is beyond its limits "
                        f"[{lower[j]:g}, {upper[j]:g}]")
    return home


def read_arm(path, base_link: str, tip_link: str, *, package_dirs=(),
             frozen: dict | None = None, home=None, sphere_width: float = 0.0,
             max_spheres: int | None = None, spheres_per_link: dict | None = None) -> dict:
    """:meth:`tdmp.SerialArm.from_urdf`'s work: the chain from ``base_link`` to ``tip_link``
    of the URDF at ``path`` and its sphere model, as the arm's constructor arguments (the
    parameters are ``from_urdf``'s)."""
    path = as_path(path, "SerialArm URDF")
    package_dirs, frozen, spheres_per_link, sphere_width, max_spheres = _checked_settings(
        base_link, tip_link, package_dirs, frozen, spheres_per_link, sphere_width,
        max_spheres)
    joints, collisions = parse_urdf(path)
    chain = chain_joints(path, joints, base_link, tip_link)
    links = [base_link] + [j.child for j in chain]
    steps, names, lower, upper = _chain_steps(path, chain, frozen, base_link, tip_link)
    sphere_frames, sphere_links, centers, radii = [], [], [], []
    for link_name, elements in collisions.items():
        attached = attachment(path, link_name, links, joints, frozen) if elements else None
        if attached is None:
            continue   # no geometry, or not connected to the chain (above the base)
        transform, chain_link = attached
        triangles = collision_triangles(elements, link_name, path, package_dirs)
        triangles = triangles @ transform[:3, :3].T + transform[:3, 3]
        n = min(spheres_for(triangles, sphere_width), max_spheres)
        c, r = fit_link_spheres(triangles, spheres_per_link.get(link_name, n))
        sphere_frames += [links.index(chain_link)] * len(r)
        sphere_links += [link_name] * len(r)
        centers.append(c)
        radii.append(r)
    unknown = set(frozen) - {j.name for j in joints.values()}
    if unknown:
        raise TdmpError(f"{path}: frozen names joints the URDF does not have: "
                        f"{sorted(unknown)}")
    lower, upper = np.array(lower), np.array(upper)
    home = _checked_home(home, names, lower, upper)
    return {"name": path.stem, "joint_names": tuple(names), "base_link": base_link,
            "tip_link": tip_link, "chain_steps": tuple(steps),
            "sphere_frames": tuple(sphere_frames),
            "sphere_links": tuple(sphere_links),
            "sphere_centers": np.concatenate(centers) if centers else np.zeros((0, 3)),
            "sphere_radii": np.concatenate(radii) if radii else np.zeros(0),
            "lower": lower, "upper": upper, "home": home, "urdf": path,
            "package_dirs": tuple(package_dirs), "frozen": dict(frozen)}
