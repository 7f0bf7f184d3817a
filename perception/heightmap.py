"""Orthographic top-down heightmap of the workspace, built from depth and the camera pose.

Cell (row i, col j) covers the square centred at world x = xmin + (j + 0.5) * res,
y = ymin + (i + 0.5) * res: columns run along +x, rows along +y (so `height[i, j]` printed as an
image has +y pointing down). Each cell keeps the highest observed point; cells no ray reached are
NaN in `height` and False in `observed`, never a silent 0 (0 means "table seen here").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.frame import Frame
from perception.profiling import timed
from perception.task import WORKSPACE_HALF_EXTENT

Bounds = tuple[tuple[float, float], tuple[float, float]]
WORKSPACE: Bounds = ((-WORKSPACE_HALF_EXTENT, WORKSPACE_HALF_EXTENT), (-WORKSPACE_HALF_EXTENT, WORKSPACE_HALF_EXTENT))


@dataclass(frozen=True)
class Heightmap:
    """A top-down grid over `bounds` at `resolution` m/cell (layout in the module docstring)."""

    height: np.ndarray
    """(H, W) float32 metres above the table (z), NaN where unobserved."""
    color: np.ndarray
    """(H, W, 3) uint8 colour of the highest point, 0 where unobserved."""
    target: np.ndarray
    """(H, W) bool: the highest point belongs to the target."""
    observed: np.ndarray
    """(H, W) bool: at least one point fell in the cell."""
    bounds: Bounds
    """((xmin, xmax), (ymin, ymax)) in metres."""
    resolution: float
    """Cell size in metres."""
    instance: np.ndarray | None = None
    """(H, W) int32 instance id of the highest point (0: table or unobserved); None if not computed."""

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World x of each column and y of each row."""
        (xmin, _), (ymin, _) = self.bounds
        cols, rows = self.height.shape[1], self.height.shape[0]
        return (xmin + (np.arange(cols) + 0.5) * self.resolution,
                ymin + (np.arange(rows) + 0.5) * self.resolution)


def grid_shape(bounds: Bounds, resolution: float) -> tuple[int, int]:
    """(rows, cols) of a grid over `bounds`."""
    (xmin, xmax), (ymin, ymax) = bounds
    return int(round((ymax - ymin) / resolution)), int(round((xmax - xmin) / resolution))


@timed("heightmap")
def heightmap(frame: Frame, bounds: Bounds = WORKSPACE, resolution: float = 0.0025) -> Heightmap:
    """Project every depth return into the grid and keep the highest point per cell."""
    rows, cols = grid_shape(bounds, resolution)
    (xmin, _), (ymin, _) = bounds
    valid = frame.depth > 0
    points = frame.points_world(valid)
    colors = frame.rgb[valid]
    ids = frame.instance[valid].astype(np.int32)

    # Cell of each point; drop those outside the workspace.
    j = np.floor((points[:, 0] - xmin) / resolution).astype(np.int64)
    i = np.floor((points[:, 1] - ymin) / resolution).astype(np.int64)
    inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    cell, z = i[inside] * cols + j[inside], points[inside, 2].astype(np.float32)
    colors, ids = colors[inside], ids[inside]

    # Highest point per cell, then the points that reach it (ties: any one wins) give colour and id.
    height = np.full(rows * cols, -np.inf, dtype=np.float32)
    np.maximum.at(height, cell, z)
    top = z == height[cell]
    color = np.zeros((rows * cols, 3), dtype=np.uint8)
    instance = np.zeros(rows * cols, dtype=np.int32)
    color[cell[top]] = colors[top]
    instance[cell[top]] = ids[top]
    height[np.isinf(height)] = np.nan
    instance = instance.reshape(rows, cols)
    return Heightmap(height=height.reshape(rows, cols), color=color.reshape(rows, cols, 3),
                     target=(instance == frame.target_id) & (instance > 0),
                     observed=~np.isnan(height).reshape(rows, cols), bounds=bounds, resolution=resolution,
                     instance=instance)


def merge(a: Heightmap, b: Heightmap) -> Heightmap:
    """Fuse two views of the same grid: per cell the higher observation wins; unobserved cells stay NaN."""
    if a.bounds != b.bounds or a.resolution != b.resolution or a.height.shape != b.height.shape:
        raise ValueError("heightmaps must share bounds and resolution to be merged")
    # NaN-aware "b is higher": an unobserved side never wins.
    take_b = b.observed & (~a.observed | (b.height > a.height))
    return Heightmap(height=np.where(take_b, b.height, a.height),
                     color=np.where(take_b[..., None], b.color, a.color),
                     target=np.where(take_b, b.target, a.target),
                     observed=a.observed | b.observed, bounds=a.bounds, resolution=a.resolution,
                     instance=None if a.instance is None or b.instance is None else np.where(take_b, b.instance, a.instance))
