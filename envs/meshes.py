"""Mesh files read the way PyBullet reads them: OBJ polygons triangulated, one convex hull per OBJ group.

open3d's reader skips polygons with more than three corners (some YCB packs write their faces as
`f a//n b//n c//n d//n` quads) and returns an empty mesh for them, so OBJ and binary STL are parsed
here. PyBullet collides a dynamic body's OBJ mesh as the convex hull of each `o`/`g` group, and the
raycast camera draws the same hulls (`collision_triangles`), so what the camera sees is what the
fingers touch.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np


class MeshError(ValueError):
    """A mesh file that cannot be read, or reads as no triangles; the message is one line and names the file."""


@dataclass(frozen=True)
class Mesh:
    """Triangles of a mesh file, with the OBJ group each one belongs to (0 for other formats)."""

    vertices: np.ndarray
    """(N, 3) float64."""
    triangles: np.ndarray
    """(M, 3) int64 vertex indices."""
    groups: np.ndarray
    """(M,) int64 group index per triangle."""


def _obj_index(token: str, count: int) -> int:
    """A face corner `v`, `v/t`, `v//n` or `v/t/n` -> 0-based vertex index (negative = from the end)."""
    index = int(token.split("/")[0])
    return index - 1 if index > 0 else count + index


def read_obj(path: Path) -> Mesh:
    """Vertices and fan-triangulated faces of an OBJ file; a new group at every `o` or `g` line."""
    vertices: list[tuple[float, float, float]] = []
    triangles: list[tuple[int, int, int]] = []
    groups: list[int] = []
    group, group_used = 0, False
    with open(path, encoding="utf-8", errors="replace") as handle:
        for number, line in enumerate(handle, start=1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    vertices.append((float(parts[1]), float(parts[2]), float(parts[3])))
                elif parts[0] == "f":
                    corners = [_obj_index(token, len(vertices)) for token in parts[1:]]
                    if len(corners) < 3 or not all(0 <= c < len(vertices) for c in corners):
                        raise ValueError("a face needs three corners among the vertices before it")
                    triangles += [(corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)]
                    groups += [group] * (len(corners) - 2)
                    group_used = True
                elif parts[0] in ("o", "g") and group_used:
                    group, group_used = group + 1, False
            except (ValueError, IndexError) as error:
                raise MeshError(f"{path}, line {number}: cannot read {parts[0]!r} ({error})") from None
    return Mesh(np.asarray(vertices, dtype=np.float64).reshape(-1, 3), np.asarray(triangles, dtype=np.int64).reshape(-1, 3),
                np.asarray(groups, dtype=np.int64))


def read_binary_stl(path: Path) -> Mesh:
    """Triangles of a binary STL file (each its own three vertices)."""
    data = path.read_bytes()
    count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if len(data) != 84 + 50 * count:
        raise MeshError(f"{path}: not a binary STL (PyBullet cannot read ASCII STL); save it as binary STL or OBJ")
    records = np.frombuffer(data, dtype=np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("extra", "<u2")]),
                            count=count, offset=84)
    vertices = records["corners"].reshape(-1, 3).astype(np.float64)
    return Mesh(vertices, np.arange(len(vertices), dtype=np.int64).reshape(-1, 3), np.zeros(count, dtype=np.int64))


def read_mesh(path: str | Path) -> Mesh:
    """An OBJ or binary STL file's triangles; MeshError if it cannot be read or holds none."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".obj", ".stl"):
        raise MeshError(f"{path}: only .obj and binary .stl meshes are supported")
    try:
        mesh = read_obj(path) if suffix == ".obj" else read_binary_stl(path)
    except OSError as error:
        raise MeshError(f"{path}: cannot read ({error.strerror})") from None
    if len(mesh.triangles) == 0:
        raise MeshError(f"{path}: no triangles could be read from this mesh")
    return mesh


@lru_cache(maxsize=256)
def _hulls(path: str, stamp: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    mesh = read_mesh(path)
    vertices, triangles, offset = [], [], 0
    for group in np.unique(mesh.groups):
        faces = mesh.triangles[mesh.groups == group]
        points = mesh.vertices[np.unique(faces)]
        try:
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                hull, _ = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).compute_convex_hull()
            part_vertices, part_triangles = np.asarray(hull.vertices), np.asarray(hull.triangles)
        except RuntimeError:  # flat or degenerate: qhull has no hull; draw the faces as they are
            part_vertices, part_triangles = mesh.vertices, faces
        vertices.append(part_vertices)
        triangles.append(part_triangles + offset)
        offset += len(part_vertices)
    return np.concatenate(vertices), np.concatenate(triangles)


def collision_triangles(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the convex hull of each group of a mesh file: what PyBullet collides with."""
    path = Path(path)
    stat = path.stat()
    return _hulls(str(path), (stat.st_mtime_ns, stat.st_size))
