"""A pixel-wise action (primitive, rotation, pixel) decoded into one of the env's primitive commands.

- grasp at cell (i, j), rotation r: a top-down grasp centred on the cell, closing axis along theta_r,
  fingers fully open, the grasp point `GRASP_DEPTH` below the cell's height (not below `MIN_GRASP_Z`);
- push at (i, j), r: closed fingers lowered at the cell (`PUSH_Z`, stopping on contact) and slid
  `PUSH_LENGTH` along theta_r (VPG's 10 cm push starting at the pixel);
- remove (MPGNet's "move") at (i, j), r: the grasp above on the object on top of the cell, carried out
  of the workspace and dropped; a cell with no object on it has nothing to remove (infeasible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.pixelwise.observation import PixelObservation, cell_position
from agents.pixelwise.rotation import ROTATIONS, angle
from envs.primitives import Command, GraspCommand, InfeasibleCommand, PushCommand, RemoveCommand
from perception.grasp_types import PANDA_HAND

GRASP_DEPTH = 0.02
"""How far below the cell's top the grasp point (the TCP, 1.5 cm above the fingertips) goes."""
MIN_GRASP_Z = 0.02
"""Lowest TCP height: the fingertips stop 5 mm above the table."""
PUSH_Z = 0.025
"""TCP height the push descends to (fingertips 1 cm above the table) unless something stops it first."""
PUSH_LENGTH = 0.10
"""VPG's push length."""
PRIMITIVES = ("grasp", "push", "remove")
"""The env primitives a pixel action may name."""


@dataclass(frozen=True)
class PixelAction:
    """Primitive, rotation index and heightmap cell."""

    primitive: str
    rotation: int
    row: int
    col: int

    def __post_init__(self) -> None:
        if self.primitive not in PRIMITIVES:
            raise ValueError(f"unknown primitive {self.primitive!r}; known: {', '.join(PRIMITIVES)}")
        if not 0 <= self.rotation < ROTATIONS:
            raise ValueError(f"rotation must be in [0, {ROTATIONS}), got {self.rotation}")

    @property
    def degrees(self) -> float:
        return float(np.degrees(angle(self.rotation)))


def top_down_pose(x: float, y: float, z: float, theta: float) -> np.ndarray:
    """A grasp frame approaching straight down at (x, y, z), closing axis at `theta` in the xy plane."""
    c, s = np.cos(theta), np.sin(theta)
    pose = np.eye(4)
    pose[:3, 0] = [c, s, 0.0]  # closing axis
    pose[:3, 2] = [0.0, 0.0, -1.0]  # approach
    pose[:3, 1] = np.cross(pose[:3, 2], pose[:3, 0])
    pose[:3, 3] = [x, y, z]
    return pose


def decode(action: PixelAction, observation: PixelObservation) -> Command:
    """The env command for `action` on the heightmap it was chosen on."""
    rows, cols = observation.height.shape
    if not (0 <= action.row < rows and 0 <= action.col < cols):
        raise ValueError(f"cell ({action.row}, {action.col}) is outside the {rows}x{cols} heightmap")
    x, y = cell_position(action.row, action.col)
    theta = angle(action.rotation)
    if action.primitive == "push":
        return PushCommand(np.array([x, y, PUSH_Z]), np.array([np.cos(theta), np.sin(theta), 0.0]), PUSH_LENGTH)
    z = max(float(observation.height[action.row, action.col]) - GRASP_DEPTH, MIN_GRASP_Z)
    pose = top_down_pose(x, y, z, theta)
    if action.primitive == "grasp":
        return GraspCommand(pose, PANDA_HAND.max_width)
    object_id = int(observation.instance[action.row, action.col])
    if object_id == 0:
        return InfeasibleCommand("remove", "no_object_at_pixel")
    return RemoveCommand(object_id, pose, PANDA_HAND.max_width)
