"""Reading a URDF: its joints, its links' collision geometry (STL meshes, boxes) and the tree.

:func:`parse_urdf` gives the joints by child link and the collision elements by link;
:func:`chain_joints` the joints from a base link to a tip link; :func:`collision_triangles`
turns a link's elements into triangles in the link's frame (meshes found by
:func:`resolve_mesh`, read by :func:`read_stl`); :func:`attachment` walks from a link to the
chain through fixed and frozen joints.
"""

from __future__ import annotations

import math
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..util.validation import MAX_MAGNITUDE, TdmpError

__all__ = ["attachment", "chain_joints", "collision_triangles", "parse_urdf", "read_stl",
           "resolve_mesh", "rpy_matrix"]


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


# ----------------------------------------------------------------------------- URDF
@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    rotation: np.ndarray      # origin, (3, 3)
    translation: np.ndarray   # origin, (3,)
    axis: np.ndarray          # unit, (3,)
    lower: float
    upper: float
    mimic: bool = False


def _vector(element, attribute: str, default: str, where: str) -> np.ndarray:
    text = element.get(attribute, default) if element is not None else default
    try:
        value = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        raise TdmpError(f"{where}: {attribute}={text!r} is not three numbers") from None
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise TdmpError(f"{where}: {attribute}={text!r} is not three finite numbers")
    if np.max(np.abs(value)) > MAX_MAGNITUDE:
        raise TdmpError(f"{where}: {attribute}={text!r} is too large (keep values within "
                        f"{MAX_MAGNITUDE:g})")
    return value


def _origin(element, where: str) -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin")
    return (rpy_matrix(_vector(origin, "rpy", "0 0 0", where)),
            _vector(origin, "xyz", "0 0 0", where))


def parse_urdf(path: Path):
    """The URDF's joints by child link name, and its links' ``<collision>`` elements by link
    name. Refuses what is not a tree of supported joints: unknown joint types, missing or
    empty limits, zero axes, names used twice and a link with two parents (loops and mimic
    joints in the chain are refused by :func:`chain_joints` and the arm)."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise TdmpError(f"{path}: not a readable URDF ({exc})") from None
    if root.tag != "robot":
        raise TdmpError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    joints, names = {}, set()
    links = [link.get("name") for link in root.findall("link")]
    if len(set(links)) != len(links):
        twice = sorted({n for n in links if links.count(n) > 1})
        raise TdmpError(f"{path}: link names used twice: {twice}")
    for element in root.findall("joint"):
        name = element.get("name", "?")
        where = f"{path}: joint {name!r}"
        if name in names:
            raise TdmpError(f"{where}: the name is used twice")
        names.add(name)
        kind = element.get("type", "")
        if kind not in ("revolute", "continuous", "prismatic", "fixed"):
            raise TdmpError(f"{where}: joint type {kind!r} is not supported (revolute, "
                            f"continuous, prismatic or fixed)")
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None:
            raise TdmpError(f"{where}: needs <parent> and <child>")
        rotation, translation = _origin(element, where)
        axis = _vector(element.find("axis"), "xyz", "1 0 0", where)
        norm = float(np.linalg.norm(axis))
        if kind != "fixed" and norm < 1e-12:
            raise TdmpError(f"{where}: the axis is zero")
        limit = element.find("limit")
        lower, upper = -np.inf, np.inf
        if kind in ("revolute", "prismatic"):
            if limit is None:
                raise TdmpError(f"{where}: a {kind} joint needs <limit lower= upper=>")
            if limit.get("lower") is None or limit.get("upper") is None:
                raise TdmpError(f"{where}: <limit> needs lower= and upper= (URDF's default 0 "
                                f"for both would lock the joint)")
            try:
                lower, upper = float(limit.get("lower")), float(limit.get("upper"))
            except ValueError:
                raise TdmpError(f"{where}: the limits are not numbers") from None
            if not lower <= upper or not (np.isfinite(lower) and np.isfinite(upper)):
                raise TdmpError(f"{where}: limits [{lower:g}, {upper:g}] are not an interval")
        mimic = element.find("mimic") is not None
        if child.get("link") in joints:
            raise TdmpError(f"{where}: link {child.get('link')!r} already has a parent joint "
                            f"({joints[child.get('link')].name!r}); a URDF is a tree")
        joints[child.get("link")] = _Joint(name, kind, parent.get("link"), child.get("link"),
                                           rotation, translation, axis / max(norm, 1e-300),
                                           lower, upper, mimic)
    collisions = {}
    for link in root.findall("link"):
        collisions[link.get("name")] = link.findall("collision")
    return joints, collisions


def read_stl(path) -> np.ndarray:
    """Triangles of an STL file (binary or ASCII): shape (m, 3, 3), m >= 1, finite."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TdmpError(f"{path}: cannot read the mesh ({exc.strerror or exc})") from None
    triangles = None
    if len(data) >= 84:
        count = struct.unpack_from("<I", data, 80)[0]
        if len(data) == 84 + 50 * count:
            records = np.frombuffer(data, dtype=np.dtype([("normal", "<f4", 3),
                                                          ("vertices", "<f4", (3, 3)),
                                                          ("attribute", "<u2")]),
                                    count=count, offset=84)
            triangles = records["vertices"].astype(float)
    if triangles is None:
        text = data.decode("ascii", errors="replace")
        vertices = [line.split()[1:] for line in text.splitlines()
                    if line.strip().startswith("vertex")]
        try:
            triangles = np.array([[float(v) for v in vertex] for vertex in vertices],
                                 dtype=float)
        except ValueError:
            raise TdmpError(f"{path}: not an STL file (a vertex that is not three "
                            f"numbers)") from None
        if not vertices or triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) % 3:
            raise TdmpError(f"{path}: not an STL file")
        triangles = triangles.reshape(-1, 3, 3)
    if not len(triangles):
        raise TdmpError(f"{path}: the mesh has no triangles")
    if not np.all(np.isfinite(triangles)) or np.max(np.abs(triangles)) > MAX_MAGNITUDE:
        raise TdmpError(f"{path}: the mesh has coordinates that are not finite or above "
                        f"{MAX_MAGNITUDE:g}")
    return triangles


def _box_triangles(size: np.ndarray) -> np.ndarray:
    half = np.asarray(size, dtype=float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = corners * half
    # Any triangulation serves: only the vertices matter for containment in a sphere.
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return corners[np.array(faces)]


def collision_triangles(elements, link: str, path: Path, package_dirs) -> np.ndarray:
    """The link's collision geometry as triangles in the link's frame."""
    parts = []
    for element in elements:
        where = f"{path}: link {link!r} collision"
        rotation, translation = _origin(element, where)
        geometry = element.find("geometry")
        shape = list(geometry)[0] if geometry is not None and len(geometry) else None
        if shape is None:
            raise TdmpError(f"{where}: no geometry")
        if shape.tag == "mesh":
            scale = _vector(shape, "scale", "1 1 1", where)
            if not shape.get("filename"):
                raise TdmpError(f"{where}: <mesh> without a filename")
            triangles = read_stl(resolve_mesh(shape.get("filename"), path, package_dirs)) * scale
            if np.max(np.abs(triangles)) > MAX_MAGNITUDE:
                raise TdmpError(f"{where}: the scaled mesh is too large (coordinates above "
                                f"{MAX_MAGNITUDE:g})")
        elif shape.tag == "box":
            if shape.get("size") is None:
                raise TdmpError(f"{where}: <box> without a size")
            triangles = _box_triangles(_vector(shape, "size", "0 0 0", where))
        else:
            raise TdmpError(f"{where}: <{shape.tag}> is not supported (meshes and boxes)")
        parts.append(triangles @ rotation.T + translation)
    return np.concatenate(parts) if parts else np.empty((0, 3, 3))


def resolve_mesh(filename: str, urdf: Path, package_dirs) -> Path:
    """The file a URDF mesh name (``package://...``, relative or absolute) refers to."""
    if filename.startswith("package://"):
        relative = filename[len("package://"):]
        for base in package_dirs:
            candidate = Path(base) / relative
            if candidate.is_file():
                return candidate
        raise TdmpError(f"{urdf}: mesh {filename} not found under {list(map(str, package_dirs))}")
    candidate = Path(filename.removeprefix("file://"))
    candidate = candidate if candidate.is_absolute() else urdf.parent / candidate
    if not candidate.is_file():
        raise TdmpError(f"{urdf}: mesh {filename} not found (or not a file)")
    return candidate


def chain_joints(path: Path, joints: dict, base_link: str, tip_link: str) -> list:
    """The joints from ``base_link`` to ``tip_link``, base first."""
    chain = []
    link = tip_link
    while link != base_link:
        if link not in joints:
            raise TdmpError(f"{path}: no chain from {base_link!r} to {tip_link!r} (link "
                            f"{link!r} has no parent joint)")
        if len(chain) > len(joints):
            raise TdmpError(f"{path}: the joints from {tip_link!r} towards the base "
                            f"form a loop (a URDF is a tree)")
        chain.append(joints[link])
        link = joints[link].parent
    chain.reverse()
    return chain


def attachment(path: Path, link_name: str, links: list, joints: dict, frozen: dict):
    """(transform from the link to its nearest chain link, that chain link), through fixed
    and frozen joints; None if the link is not below the chain."""
    transform = np.eye(4)
    current = link_name
    hops = 0
    while current not in links:
        joint = joints.get(current)
        hops += 1
        if joint is None or hops > len(joints):
            return None   # above the base, or a loop
        local = np.eye(4)
        local[:3, :3], local[:3, 3] = joint.rotation, joint.translation
        if joint.kind != "fixed":
            value = frozen.get(joint.name, float(np.clip(0.0, joint.lower, joint.upper)))
            if not joint.lower <= value <= joint.upper:
                raise TdmpError(f"{path}: frozen {joint.name!r} = {value:g} is beyond "
                                f"its limits [{joint.lower:g}, {joint.upper:g}]")
            motion = np.eye(4)
            if joint.kind == "prismatic":
                motion[:3, 3] = joint.axis * value
            else:
                motion[:3, :3] = _rodrigues(joint.axis, value)
            local = local @ motion
        transform = local @ transform
        current = joint.parent
    return transform, current


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
