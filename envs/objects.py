"""Objects: a built-in catalogue of YCB-like objects, user object folders, and spawning into PyBullet.

Conventions:

- World: z up, metres, kilograms; the table top is z = 0.
- Built-in objects carry the names (YCB ids without the number prefix), sizes and masses of the YCB
  object set (Calli et al., "The YCB Object and Model Set", IEEE RAM 2015, table of objects). Each
  is built from convex primitives (`Part`), so nothing is downloaded and no mesh file is read.
  Concave objects (mug, bowl, banana) are convex decompositions by construction: a ring of thin
  boxes, a chain of capsules.
- A body frame's origin is the centre of the object's bounding box and its axes are the object's
  canonical pose: boxes, cans and bottles standing, mug and bowl open side up, banana and lemon
  lying flat. PyBullet puts the centre of mass at the base frame, so `getBasePositionAndOrientation`
  is the object's centre. Inertia is PyBullet's: a single primitive's own (solid), a compound's that
  of its bounding box, which is close to the real value for these mostly hollow objects.
- Collision and visual shapes are created once per (client, spec) and reused, because PyBullet never
  frees shapes (`removeBody` leaves them). `resetSimulation` does free them, so whoever calls it
  must call `clear_shape_cache(client)` right after (`envs.simulation.Simulation.reset` does).
"""

from __future__ import annotations

import colorsys
import copy
import hashlib
import json
import logging
import math
import os
import tempfile
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from envs.meshes import MeshError, read_mesh
from envs.simulation import quiet_stdout

PART_KINDS = ("box", "cylinder", "sphere", "capsule")
MESH_SUFFIXES = (".obj", ".stl")
URDF_SUFFIX = ".urdf"
MODEL_URDF = "model.urdf"
"""The URDF of a folder-per-object entry (the PyBullet YCB packs' layout)."""
SIDECAR_KEYS = ("mass", "scale", "rgba")

USER_DENSITY = 500.0
"""kg/m^3 times the bounding-box volume: the mass of a user mesh without a sidecar mass."""
USER_MASS_RANGE = (0.02, 1.5)
USER_DIAGONAL_RANGE = (0.01, 0.60)
"""Metres: the bounding-box diagonal a user object may have after scaling."""

LATERAL_FRICTION = 0.8
ROLLING_FRICTION = 0.001
SPINNING_FRICTION = 0.001

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_log = logging.getLogger(__name__)


class ObjectCatalogueError(ValueError):
    """One-line, user-facing message."""


@dataclass(frozen=True)
class Part:
    """One convex primitive of an object, in the object's body frame."""

    kind: str
    """"box" | "cylinder" | "sphere" | "capsule"."""
    size: tuple[float, ...]
    """box: full extents (x, y, z); cylinder/capsule: (radius, length along local z); sphere: (radius,)."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = _IDENTITY
    """Quaternion x, y, z, w."""

    def __post_init__(self) -> None:
        # Coerce to tuples of floats so a Part built from lists or numpy values stays hashable.
        for name in ("size", "position", "orientation"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        expected = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1}.get(self.kind)
        if expected is None:
            raise ObjectCatalogueError(f"unknown part kind {self.kind!r}; choose one of {', '.join(PART_KINDS)}")
        if len(self.size) != expected or min(self.size) <= 0:
            raise ObjectCatalogueError(f"a {self.kind} part needs {expected} positive sizes, got {self.size}")
        if len(self.position) != 3 or len(self.orientation) != 4:
            raise ObjectCatalogueError("a part needs a 3-vector position and an (x, y, z, w) quaternion")


@dataclass(frozen=True)
class ObjectSpec:
    """An object the simulator can spawn: primitives (built-in), a mesh file or a single-link URDF."""

    name: str
    """YCB-style snake_case name, e.g. "sugar_box"; the file stem for user objects."""
    mass: float
    """kg."""
    rgba: tuple[float, float, float, float]
    parts: tuple[Part, ...] = ()
    """Built-in objects: a compound of convex primitives."""
    mesh_path: Path | None = None
    """User object: a .obj or binary .stl mesh (collision: its convex hull, one per OBJ `o` group)."""
    urdf_path: Path | None = None
    """User object: a single-link .urdf file."""
    scale: float = 1.0
    """Applied to user meshes and URDFs."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "rgba", tuple(float(v) for v in self.rgba))
        object.__setattr__(self, "parts", tuple(self.parts))
        for name in ("mesh_path", "urdf_path"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)))
        sources = sum((bool(self.parts), self.mesh_path is not None, self.urdf_path is not None))
        if sources != 1:
            raise ObjectCatalogueError(f"object {self.name!r} needs exactly one of parts, mesh_path, urdf_path")
        if not self.mass > 0 or not self.scale > 0:
            raise ObjectCatalogueError(f"object {self.name!r} needs a positive mass and scale")
        if len(self.rgba) != 4:
            raise ObjectCatalogueError(f"object {self.name!r} needs an rgba colour of 4 values")


# Building blocks of the catalogue.
def _quat(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> tuple[float, float, float, float]:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return tuple(pybullet.getQuaternionFromEuler((roll, pitch, yaw)))


def _rotation(quaternion: Sequence[float]) -> np.ndarray:
    return np.asarray(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)


def _part_half_extents(part: Part) -> np.ndarray:
    """Half extents of a part's axis-aligned bounding box in the body frame (exact for each kind)."""
    rot = _rotation(part.orientation)
    if part.kind == "box":
        return np.abs(rot) @ (0.5 * np.asarray(part.size))
    if part.kind == "sphere":
        return np.full(3, part.size[0])
    radius, length = part.size
    axis = np.abs(rot[:, 2])
    if part.kind == "capsule":
        return axis * length / 2 + radius
    # A disc of radius r whose normal is `axis` reaches r * sqrt(1 - axis_i^2) along world axis i.
    return axis * length / 2 + radius * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))


def _bounds(parts: Sequence[Part]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the parts' bounding box in the body frame."""
    centres = np.array([p.position for p in parts])
    halves = np.array([_part_half_extents(p) for p in parts])
    return (centres - halves).min(axis=0), (centres + halves).max(axis=0)


def _centred(parts: Sequence[Part]) -> tuple[Part, ...]:
    """The parts moved so their bounding-box centre is the body origin."""
    lo, hi = _bounds(parts)
    shift = -(lo + hi) / 2
    return tuple(Part(p.kind, p.size, tuple(np.asarray(p.position) + shift), p.orientation) for p in parts)


def _spec(name: str, mass: float, rgba: tuple[float, float, float], parts: Sequence[Part]) -> ObjectSpec:
    return ObjectSpec(name, mass, (*rgba, 1.0), _centred(parts))


def _box(name: str, extents: tuple[float, float, float], mass: float,
         rgb: tuple[float, float, float]) -> ObjectSpec:
    return _spec(name, mass, rgb, [Part("box", extents)])


def _can(name: str, diameter: float, height: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    return _spec(name, mass, rgb, [Part("cylinder", (diameter / 2, height))])


def _ball(name: str, diameter: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    return _spec(name, mass, rgb, [Part("sphere", (diameter / 2,))])


def _fruit(name: str, diameter: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    """A sphere with a shallow flat foot: like the plastic YCB fruit, it comes to rest instead of rolling away."""
    r = diameter / 2
    foot = Part("cylinder", (0.45 * r, 0.06 * r), (0.0, 0.0, -0.97 * r))
    return _spec(name, mass, rgb, [Part("sphere", (r,)), foot])


def _lying_capsule(name: str, diameter: float, length: float, mass: float,
                   rgb: tuple[float, float, float]) -> ObjectSpec:
    """An elongated fruit lying along x: `length` tip to tip."""
    capsule = Part("capsule", (diameter / 2, length - diameter), orientation=_quat(pitch=math.pi / 2))
    return _spec(name, mass, rgb, [capsule])


def _bottle(name: str, body: tuple[float, float, float], shoulder: tuple[float, float, float],
            cap_diameter: float, cap_height: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    """A box body, a narrower box shoulder and a cylinder cap stacked along z."""
    z_shoulder = body[2] + shoulder[2] / 2
    z_cap = body[2] + shoulder[2] + cap_height / 2
    return _spec(name, mass, rgb, [Part("box", body, (0.0, 0.0, body[2] / 2)),
                                   Part("box", shoulder, (0.0, 0.0, z_shoulder)),
                                   Part("cylinder", (cap_diameter / 2, cap_height), (0.0, 0.0, z_cap))])


def _banana(length: float, thickness: float, mass: float, rgb: tuple[float, float, float],
            segments: int = 5, arc: float = 1.08) -> ObjectSpec:
    """Capsules joined end to end along a circular arc of `arc` radians in the x-y plane (lying flat)."""
    radius = (length - thickness) / (2 * math.sin(arc / 2))  # the chord between the end caps' centres
    angles = np.linspace(-arc / 2, arc / 2, segments + 1)
    joints = np.stack([radius * np.sin(angles), -radius * np.cos(angles), np.zeros_like(angles)], axis=1)
    parts = []
    for a, b in zip(joints[:-1], joints[1:]):
        d = b - a
        parts.append(Part("capsule", (thickness / 2, float(np.linalg.norm(d))), tuple((a + b) / 2),
                          _quat(pitch=math.pi / 2, yaw=math.atan2(d[1], d[0]))))
    return _spec("banana", mass, rgb, parts)


def _ring(n: int, apothem: float, thickness: float, height: float, tilt: float = 0.0) -> list[Part]:
    """`n` thin boxes around the z axis whose outer faces form a regular n-gon of `apothem` at the top.

    Each panel rises from z = 0 over `height` and leans outwards by `tilt` radians (0: a straight wall);
    its width closes the polygon at the top, so panels overlap below instead of leaving gaps.
    """
    width = 2 * apothem * math.tan(math.pi / n)
    slant = height / math.cos(tilt)
    bottom = apothem - height * math.tan(tilt)  # outer face radius at z = 0
    # Panel centre: middle of its outer face, moved inwards by half the thickness along the face normal.
    r_mid = (bottom + apothem) / 2 - thickness / 2 * math.cos(tilt)
    z_mid = height / 2 + thickness / 2 * math.sin(tilt)
    parts = []
    for k in range(n):
        yaw = 2 * math.pi * k / n
        parts.append(Part("box", (thickness, width, slant), (r_mid * math.cos(yaw), r_mid * math.sin(yaw), z_mid),
                          _quat(pitch=tilt, yaw=yaw)))
    return parts


def _mug(diameter: float, height: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    """A 12-sided wall, a bottom disc and a three-box handle on +x with a finger hole."""
    a, wall, floor = diameter / 2, 0.006, 0.008
    parts = _ring(12, a, wall, height)
    parts.append(Part("cylinder", (a - 0.004, floor), (0.0, 0.0, floor / 2)))
    for z in (0.22 * height, 0.80 * height):  # the handle's two arms, overlapping the wall
        parts.append(Part("box", (0.030, 0.012, 0.008), (a + 0.011, 0.0, z)))
    parts.append(Part("box", (0.008, 0.012, 0.58 * height + 0.008), (a + 0.024, 0.0, 0.51 * height)))
    return _spec("mug", mass, rgb, parts)


def _bowl(diameter: float, height: float, mass: float, rgb: tuple[float, float, float]) -> ObjectSpec:
    """A foot disc and 12 thin panels flaring out from it to the rim."""
    rim, foot, wall = diameter / 2, 0.036, 0.005
    tilt = math.atan2(rim - foot, height)
    # The panel's inner top edge rises above the rim by wall * sin(tilt); lower the wall to keep `height`.
    wall_height = height - wall * math.sin(tilt)
    parts = _ring(12, rim, wall, wall_height, tilt=tilt)
    parts.append(Part("cylinder", (foot + 0.004, 0.006), (0.0, 0.0, 0.003)))
    return _spec("bowl", mass, rgb, parts)


@lru_cache(maxsize=1)
def _catalogue() -> tuple[ObjectSpec, ...]:
    # Sizes are the YCB table's (mm -> m), in the order x, y, z of the canonical pose; masses in kg.
    # Ordered by YCB id. Objects wider than the 8 cm gripper in every direction are left out (e.g.
    # master_chef_can, wood_block) except the cracker box and bleach bottle, graspable across their
    # thin side and useful as large occluders.
    return (
        _can("chips_can", 0.075, 0.250, 0.205, (0.20, 0.55, 0.30)),
        _box("cracker_box", (0.060, 0.158, 0.210), 0.411, (0.80, 0.10, 0.08)),
        _box("sugar_box", (0.038, 0.089, 0.175), 0.514, (0.96, 0.93, 0.72)),
        _can("tomato_soup_can", 0.066, 0.101, 0.349, (0.92, 0.55, 0.50)),
        _bottle("mustard_bottle", (0.050, 0.085, 0.125), (0.040, 0.060, 0.020), 0.030, 0.030, 0.603,
                (1.00, 0.78, 0.00)),
        _can("tuna_fish_can", 0.085, 0.033, 0.171, (0.55, 0.62, 0.75)),
        _box("pudding_box", (0.035, 0.110, 0.089), 0.187, (0.45, 0.28, 0.15)),
        _box("gelatin_box", (0.028, 0.085, 0.073), 0.097, (0.85, 0.20, 0.45)),
        _box("potted_meat_can", (0.050, 0.097, 0.082), 0.370, (0.25, 0.40, 0.65)),  # a rectangular tin
        _banana(0.190, 0.036, 0.066, (0.95, 0.88, 0.35)),
        _lying_capsule("strawberry", 0.0438, 0.055, 0.018, (0.90, 0.05, 0.25)),
        _fruit("apple", 0.075, 0.068, (0.62, 0.10, 0.05)),
        _lying_capsule("lemon", 0.054, 0.068, 0.029, (0.85, 0.95, 0.15)),
        _fruit("peach", 0.059, 0.033, (1.00, 0.70, 0.50)),
        _spec("pear", 0.049, (0.65, 0.80, 0.25), [  # a body, a neck and a flat foot it stands on
            Part("sphere", (0.0331,), (0.0, 0.0, 0.0331)),
            Part("sphere", (0.021,), (0.0, 0.0, 0.100 - 0.021)),
            Part("cylinder", (0.016, 0.003), (0.0, 0.0, 0.0015))]),
        _fruit("orange", 0.073, 0.047, (1.00, 0.50, 0.05)),
        _fruit("plum", 0.052, 0.025, (0.40, 0.10, 0.35)),
        _bottle("bleach_cleanser", (0.065, 0.098, 0.190), (0.045, 0.060, 0.025), 0.032, 0.035, 1.131,
                (0.85, 0.90, 1.00)),
        _bowl(0.159, 0.053, 0.147, (0.90, 0.35, 0.15)),
        _mug(0.080, 0.082, 0.118, (0.50, 0.05, 0.12)),
        _ball("tennis_ball", 0.0647, 0.058, (0.65, 0.95, 0.35)),
        _ball("racquetball", 0.0553, 0.041, (0.10, 0.25, 0.95)),
        _ball("golf_ball", 0.0427, 0.046, (0.97, 0.97, 0.97)),
        _box("foam_brick", (0.050, 0.075, 0.050), 0.028, (0.95, 0.35, 0.35)),
    )


def builtin_catalogue() -> dict[str, ObjectSpec]:
    """The built-in objects by name, in YCB id order (a fresh dict each call)."""
    return {spec.name: spec for spec in _catalogue()}


# User objects.
def _one_line(error: BaseException | str) -> str:
    return " ".join(str(error).split())


@lru_cache(maxsize=256)
def _mesh_bounds(path: Path, stamp: tuple[int, int]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Bounding box of a mesh file, cached per (path, (mtime, size)) so an edited file is read again."""
    try:
        vertices = read_mesh(path).vertices
    except MeshError as error:
        raise ObjectCatalogueError(str(error)) from None
    return tuple(vertices.min(axis=0)), tuple(vertices.max(axis=0))


def _bounds_of_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    stat = path.stat()
    lo, hi = _mesh_bounds(path, (stat.st_mtime_ns, stat.st_size))
    return np.asarray(lo), np.asarray(hi)


def _density_mass(extents: np.ndarray) -> float:
    return float(np.clip(USER_DENSITY * np.prod(extents), *USER_MASS_RANGE))


def _default_rgba(name: str) -> tuple[float, float, float, float]:
    """A colour fixed by the name (hashlib, not hash(), so it is the same in every run)."""
    hue = int(hashlib.sha1(name.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    return (*colorsys.hsv_to_rgb(hue, 0.55, 0.85), 1.0)


def _read_sidecar(path: Path) -> dict:
    """`<stem>.json` next to an object file: optional "mass" (kg), "scale" and "rgba"."""
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        return {}
    try:
        data = json.loads(sidecar.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ObjectCatalogueError(f"{sidecar}: not valid JSON ({_one_line(e)})") from None
    if not isinstance(data, dict) or not set(data) <= set(SIDECAR_KEYS):
        raise ObjectCatalogueError(f"{sidecar}: must be a JSON object with only the keys "
                                   f"{', '.join(SIDECAR_KEYS)}")
    for key in ("mass", "scale"):
        if key in data and not (isinstance(data[key], (int, float)) and data[key] > 0):
            raise ObjectCatalogueError(f"{sidecar}: {key} must be a positive number")
    rgba = data.get("rgba")
    if rgba is not None and not (isinstance(rgba, list) and len(rgba) == 4
                                 and all(isinstance(v, (int, float)) and 0 <= v <= 1 for v in rgba)):
        raise ObjectCatalogueError(f"{sidecar}: rgba must be a list of 4 numbers in [0, 1]")
    return data


def _parse_urdf(path: Path) -> tuple[ET.Element, float | None]:
    """A URDF's tree, checked to have exactly one link, and its declared mass (if any)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise ObjectCatalogueError(f"{path}: not a readable URDF ({_one_line(e)})") from None
    links = root.findall("link")
    if root.tag != "robot" or len(links) != 1:
        raise ObjectCatalogueError(f"{path}: needs a <robot> with exactly one <link>, found {len(links)}; "
                                   "articulated objects are not supported")
    mass = links[0].find("inertial/mass")
    try:
        declared = float(mass.get("value")) if mass is not None else None
    except (TypeError, ValueError):
        raise ObjectCatalogueError(f"{path}: <mass> needs a numeric value") from None
    return root, declared


def _mesh_file(urdf: Path, mesh: ET.Element) -> Path | None:
    """The file a URDF <mesh> names, relative to the URDF's folder (None for package:// and other URLs)."""
    name = mesh.get("filename") or ""
    return None if not name or "://" in name else (urdf.resolve().parent / name).resolve()


def _urdf_meshes(path: Path) -> set[Path]:
    """The mesh files a URDF uses (so they are not taken for objects of their own)."""
    root, _ = _parse_urdf(path)
    return {file for mesh in root.iter("mesh") if (file := _mesh_file(path, mesh)) is not None}


PREPARED_URDFS = Path(tempfile.gettempdir()) / "xpgrl-urdf"
"""Where `prepared_urdf` writes the URDFs PyBullet loads (named by a hash of their text)."""


@lru_cache(maxsize=256)
def _prepared(path: Path, stamp: tuple[int, int]) -> Path:
    root, _ = _parse_urdf(path)
    link = root.find("link")
    collisions = [c for c in link.findall("collision") if c.find("geometry") is not None]
    for collision in collisions:
        for mesh in collision.iter("mesh"):
            file = _mesh_file(path, mesh)
            if file is None:
                continue
            if not file.is_file():
                raise ObjectCatalogueError(f"{path}: its collision mesh {mesh.get('filename')} is missing")
            try:
                read_mesh(file)  # what the camera draws must be readable, and not empty
            except MeshError as error:
                raise ObjectCatalogueError(f"{path}: collision mesh {error}") from None
            mesh.set("filename", str(file))
    for visual in link.findall("visual"):
        meshes = list(visual.iter("mesh"))
        missing = [m.get("filename") for m in meshes if (f := _mesh_file(path, m)) is not None and not _drawable(f)]
        for mesh in meshes:
            if (file := _mesh_file(path, mesh)) is not None:
                mesh.set("filename", str(file))
        if missing:
            if not collisions:
                raise ObjectCatalogueError(f"{path}: visual mesh {missing[0]} is missing and there is no collision shape")
            _log.warning("%s: visual mesh %s is missing or unreadable; drawing its collision mesh instead", path, missing[0])
            visual.remove(visual.find("geometry"))
            visual.append(copy.deepcopy(collisions[0].find("geometry")))
    text = ET.tostring(root, encoding="unicode")
    prepared = PREPARED_URDFS / f"{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    if not prepared.is_file():
        PREPARED_URDFS.mkdir(parents=True, exist_ok=True)
        scratch = prepared.with_name(f".{prepared.name}.{os.getpid()}")
        scratch.write_text(text)
        os.replace(scratch, prepared)  # other processes may prepare the same file at the same time
    return prepared


def _drawable(mesh: Path) -> bool:
    """Whether PyBullet can read a visual mesh file without crashing (an ASCII STL makes it segfault)."""
    if not mesh.is_file():
        return False
    if mesh.suffix.lower() != ".stl":
        return True
    try:
        read_mesh(mesh)
    except MeshError:
        return False
    return True


def prepared_urdf(path: Path) -> Path:
    """The URDF PyBullet should load for `path`: mesh files by absolute path, a missing visual mesh
    replaced by the collision geometry (with a warning), a missing or unreadable collision mesh refused."""
    stat = path.stat()
    return _prepared(path.resolve(), (stat.st_mtime_ns, stat.st_size))


def _load_urdf(client: bullet_client.BulletClient, path: Path, scale: float) -> int:
    """loadURDF of the prepared `path`, PyBullet's own messages silenced; ObjectCatalogueError if it fails."""
    prepared = prepared_urdf(path)
    try:
        with quiet_stdout():
            return client.loadURDF(str(prepared), globalScaling=scale)
    except pybullet.error as e:
        raise ObjectCatalogueError(f"{path}: PyBullet cannot load this URDF ({_one_line(e)})") from None


def _urdf_extents(path: Path, scale: float) -> np.ndarray:
    """Bounding-box extents of a URDF as PyBullet loads it (in a throwaway client)."""
    with quiet_stdout():
        client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        lo, hi = client.getAABB(_load_urdf(client, path, scale))
    finally:
        client.disconnect()
    return np.asarray(hi) - np.asarray(lo)


def _user_spec(name: str, path: Path) -> ObjectSpec:
    side = _read_sidecar(path)
    scale = float(side.get("scale", 1.0))
    if path.suffix.lower() == URDF_SUFFIX:
        _, declared = _parse_urdf(path)
        extents = _urdf_extents(path, scale)
        source = {"urdf_path": path}
    else:
        lo, hi = _bounds_of_mesh(path)
        declared, extents = None, (hi - lo) * scale
        source = {"mesh_path": path}
    # PyBullet gives a link without <inertial> 1 kg; the density rule is closer for a small object.
    mass = side.get("mass") or declared or _density_mass(extents)
    diagonal = float(np.linalg.norm(extents))
    if not USER_DIAGONAL_RANGE[0] <= diagonal <= USER_DIAGONAL_RANGE[1]:
        raise ObjectCatalogueError(
            f"{path}: bounding-box diagonal {100 * diagonal:.1f} cm after scale {scale:g} is outside "
            f"{100 * USER_DIAGONAL_RANGE[0]:.0f}-{100 * USER_DIAGONAL_RANGE[1]:.0f} cm; "
            "fix the units or set \"scale\" in a sidecar .json")
    rgba = tuple(side["rgba"]) if "rgba" in side else _default_rgba(name)
    return ObjectSpec(name, float(mass), rgba, scale=scale, **source)


def _object_folder_urdf(folder: Path) -> Path | None:
    """The URDF of a folder-per-object entry: its `model.urdf`, or its only .urdf (None without any)."""
    if (folder / MODEL_URDF).is_file():
        return folder / MODEL_URDF
    urdfs = sorted(f for f in folder.iterdir() if f.is_file() and f.suffix.lower() == URDF_SUFFIX)
    if len(urdfs) > 1:
        raise ObjectCatalogueError(f"{folder}: holds {len(urdfs)} URDFs and no {MODEL_URDF}; keep one per object folder")
    return urdfs[0] if urdfs else None


def load_objects_dir(path: str | Path) -> dict[str, ObjectSpec]:
    """Objects from a folder, sorted by name; two layouts, which may be mixed:

    - files: .obj, .stl and single-link .urdf files, each an object named by its file stem;
    - one folder per object (the PyBullet YCB packs): `<name>/model.urdf` (or the folder's only .urdf) with
      its meshes beside it, named by the folder. Folders without a URDF are ignored.

    A sidecar `<stem>.json` next to an object file or URDF may set "mass" (kg, default: a URDF's own <mass>,
    else 500 kg/m^3 times the bounding-box volume, clipped to 0.02-1.5 kg), "scale" (default 1) and "rgba".
    Mesh files a URDF in the folder refers to are part of that URDF, not objects of their own. A URDF whose
    visual mesh is missing is drawn with its collision mesh (a warning); a missing or empty collision mesh
    is refused. Collision geometry of a mesh is the convex hull of each OBJ `o`/`g` group: decompose concave
    meshes beforehand (V-HACD, CoACD) into one OBJ with a group per convex piece. PyBullet's own V-HACD
    is not run here: it takes over ten seconds for a small mesh.
    """
    folder = Path(path).expanduser()
    if not folder.exists():
        raise ObjectCatalogueError(f"{folder}: objects folder does not exist")
    if not folder.is_dir():
        raise ObjectCatalogueError(f"{folder}: is not a folder")
    visible = sorted(f for f in folder.iterdir() if not f.name.startswith("."))
    # Named by the entry itself, not what a symlink points to (the packs' URDFs are all "model.urdf").
    entries = [(f.stem, f) for f in visible if f.is_file() and f.suffix.lower() in (*MESH_SUFFIXES, URDF_SUFFIX)]
    used_by_urdf = set().union(*(_urdf_meshes(f) for _, f in entries if f.suffix.lower() == URDF_SUFFIX))
    entries = [(name, f) for name, f in entries if f.resolve() not in used_by_urdf]
    entries += [(d.name, urdf) for d in visible if d.is_dir() and (urdf := _object_folder_urdf(d)) is not None]
    if not entries:
        raise ObjectCatalogueError(f"{folder}: holds no .obj, .stl or .urdf files, nor folders with a model.urdf")
    specs: dict[str, ObjectSpec] = {}
    for name, f in entries:
        if name in specs:
            other = specs[name].mesh_path or specs[name].urdf_path
            raise ObjectCatalogueError(f"{f}: duplicate object name {name!r} (also {other})")
        specs[name] = _user_spec(name, f)
    return dict(sorted(specs.items()))


# Spawning.
_SHAPES: weakref.WeakKeyDictionary[bullet_client.BulletClient, dict[ObjectSpec, tuple[int, int]]] = (
    weakref.WeakKeyDictionary())
"""Per client (dropped with it): spec -> (collision shape, visual shape)."""


def clear_shape_cache(client: bullet_client.BulletClient) -> None:
    """Forget the shapes made in `client`; call it right after `client.resetSimulation()`."""
    _SHAPES.pop(client, None)


_GEOMS = {"box": pybullet.GEOM_BOX, "cylinder": pybullet.GEOM_CYLINDER, "capsule": pybullet.GEOM_CAPSULE,
          "sphere": pybullet.GEOM_SPHERE}


def _primitive_shapes(client: bullet_client.BulletClient, parts: Sequence[Part]) -> tuple[int, int]:
    boxes = [p.kind == "box" for p in parts]
    # The array calls take every argument for every part; the ones a kind does not use are zeros.
    common = {
        "shapeTypes": [_GEOMS[p.kind] for p in parts],
        "radii": [0.0 if box else p.size[0] for p, box in zip(parts, boxes)],
        "halfExtents": [[s / 2 for s in p.size] if box else [0.0, 0.0, 0.0] for p, box in zip(parts, boxes)],
        "lengths": [p.size[1] if p.kind in ("cylinder", "capsule") else 0.0 for p in parts],
    }
    positions = [list(p.position) for p in parts]
    orientations = [list(p.orientation) for p in parts]
    collision = client.createCollisionShapeArray(**common, collisionFramePositions=positions,
                                                 collisionFrameOrientations=orientations)
    visual = client.createVisualShapeArray(**common, visualFramePositions=positions,
                                           visualFrameOrientations=orientations)
    return collision, visual


def _mesh_shapes(client: bullet_client.BulletClient, spec: ObjectSpec) -> tuple[int, int]:
    path = spec.mesh_path.resolve()  # PyBullet looks relative names up in its own data folder
    lo, hi = _bounds_of_mesh(path)
    offset = list(-(lo + hi) / 2 * spec.scale)  # puts the bounding-box centre at the body origin
    scale = [spec.scale] * 3
    try:
        with quiet_stdout():
            collision = client.createCollisionShape(pybullet.GEOM_MESH, fileName=str(path), meshScale=scale,
                                                    collisionFramePosition=offset)
            visual = client.createVisualShape(pybullet.GEOM_MESH, fileName=str(path), meshScale=scale,
                                              visualFramePosition=offset)
    except pybullet.error as e:
        raise ObjectCatalogueError(f"{path}: PyBullet cannot make a shape from this mesh "
                                   f"({_one_line(e)})") from None
    return collision, visual


def _set_dynamics(client: bullet_client.BulletClient, body: int, spec: ObjectSpec) -> None:
    client.changeVisualShape(body, -1, rgbaColor=list(spec.rgba))  # shape arrays take no colour
    client.changeDynamics(body, -1, mass=spec.mass, lateralFriction=LATERAL_FRICTION,
                          rollingFriction=ROLLING_FRICTION, spinningFriction=SPINNING_FRICTION, restitution=0.0)


def _spawn_urdf(client: bullet_client.BulletClient, spec: ObjectSpec, position: Sequence[float],
                orientation: Sequence[float]) -> int:
    """Load a single-link URDF so its bounding-box centre lands at `position`.

    The base frame stays the URDF's own (PyBullet reports its inertial frame), and loadURDF makes
    fresh shapes on every call: URDF objects are not cached.
    """
    path = spec.urdf_path
    body = _load_urdf(client, path, spec.scale)  # checked to have one link before PyBullet sees it
    lo, hi = client.getAABB(body)
    base_pos, base_orn = client.getBasePositionAndOrientation(body)
    to_base = np.asarray(base_pos) - (np.asarray(lo) + np.asarray(hi)) / 2
    pos, orn = pybullet.multiplyTransforms(position, orientation, to_base.tolist(), base_orn)
    client.resetBasePositionAndOrientation(body, pos, orn)
    return body


def spawn(client: bullet_client.BulletClient, spec: ObjectSpec, position: Sequence[float],
          orientation: Sequence[float] = _IDENTITY) -> int:
    """Create `spec` as a dynamic body with its centre at `position`; returns the body id.

    Shapes are reused for a spec already spawned in this client (see `clear_shape_cache`).
    """
    position, orientation = list(map(float, position)), list(map(float, orientation))
    if spec.urdf_path is not None:
        body = _spawn_urdf(client, spec, position, orientation)
    else:
        shapes = _SHAPES.setdefault(client, {})
        if spec not in shapes:
            shapes[spec] = _primitive_shapes(client, spec.parts) if spec.parts else _mesh_shapes(client, spec)
        collision, visual = shapes[spec]
        body = client.createMultiBody(baseMass=spec.mass, baseCollisionShapeIndex=collision,
                                      baseVisualShapeIndex=visual, basePosition=position,
                                      baseOrientation=orientation)
    _set_dynamics(client, body, spec)
    return body
