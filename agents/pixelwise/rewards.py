"""The low-level rewards of the VPG family, measured on the heightmaps before and after a motion.

VPG (Zeng et al. 2018): a grasp earns 1 when it lifts something, a push 0.5 when it changes the
heightmap. Grasping the Invisible (Yang et al. 2019) makes both target-oriented: a grasp earns 1.0
when it lifts the target and 0.5 when it was aimed at a target cell (it went for the target); a push
earns 0.5 when it frees the ring around the target, 0.25 when its path crosses the target's outline
and something moved; with the target out of sight a push is rewarded as VPG's, for changing the
scene (it searches). MPGNet's move (remove) earns 0.5 for taking an object away and 0.5 more when
that reveals more of the target.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from agents.pixelwise.actions import PUSH_LENGTH, PixelAction
from agents.pixelwise.observation import RESOLUTION, PixelObservation
from agents.pixelwise.rotation import angle

OBJECT_HEIGHT = 0.01
"""A cell at least this high (m) holds an object."""
CHANGE_HEIGHT = 0.01
"""A cell changed when its height moved by more than this."""
CHANGE_CELLS = round(300 * (0.002 / RESOLUTION) ** 2) + 1
"""VPG's "more than 300 pixels changed" at 2 mm, as an area on this grid (31 cells)."""
RING_WIDTH = 0.05
"""The ring around the target: cells within 5 cm of its outline (the gripper's fingers go there)."""
RING_FREED = 0.1
"""A push frees the ring when the share of occupied ring cells drops by at least this."""
REVEALED_CELLS = 4
"""A removal reveals the target when at least this many more target cells are visible."""


def dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    """`mask` grown by `cells` in every direction (a square structuring element)."""
    kernel = np.ones((2 * cells + 1, 2 * cells + 1), dtype=np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def changed(before: PixelObservation, after: PixelObservation) -> bool:
    """Whether more than CHANGE_CELLS cells seen in both maps changed height (VPG's change detector)."""
    both = before.observed & after.observed
    return int((np.abs(after.height - before.height) > CHANGE_HEIGHT)[both].sum()) > CHANGE_CELLS


def ring(target: np.ndarray, width: float = RING_WIDTH) -> np.ndarray:
    """Cells within `width` of the target mask, the mask itself excluded."""
    if not target.any():
        return np.zeros_like(target)
    grown = dilate(target, max(1, round(width / RESOLUTION)))
    return grown & ~target


def ring_occupancy(observation: PixelObservation) -> float:
    """Share of the target's ring cells holding an object (0 with the target out of sight)."""
    around = ring(observation.target)
    if not around.any():
        return 0.0
    return float((observation.height[around] >= OBJECT_HEIGHT).mean())


def push_path(action: PixelAction, shape: tuple[int, int]) -> np.ndarray:
    """Cells the push's fingers sweep (a 2-cell-wide line from the cell, PUSH_LENGTH along its angle)."""
    theta = angle(action.rotation)
    steps = np.linspace(0.0, PUSH_LENGTH / RESOLUTION, 2 * round(PUSH_LENGTH / RESOLUTION) + 1)
    path = np.zeros(shape, dtype=bool)
    rows = np.round(action.row + steps * np.sin(theta)).astype(int)
    cols = np.round(action.col + steps * np.cos(theta)).astype(int)
    inside = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    path[rows[inside], cols[inside]] = True
    return dilate(path, 1)


def grasp_reward(action: PixelAction, before: PixelObservation, motion: dict[str, Any], target_id: int) -> float:
    """1.0 the target lifted; 0.5 a grasp aimed at a target cell; else 0 (Grasping the Invisible)."""
    if motion.get("lifted") == target_id:
        return 1.0
    return 0.5 if before.target[action.row, action.col] else 0.0


def push_reward(action: PixelAction, before: PixelObservation, after: PixelObservation) -> float:
    """Target seen: 0.5 the ring freed, 0.25 the outline crossed and the scene changed; unseen: 0.5 if it changed."""
    moved = changed(before, after)
    if not before.target.any():
        return 0.5 if moved else 0.0
    if after.target.any() and ring_occupancy(before) - ring_occupancy(after) >= RING_FREED:
        return 0.5
    outline = ring(before.target, width=2 * RESOLUTION) | before.target
    return 0.25 if moved and (push_path(action, before.target.shape) & outline).any() else 0.0


def remove_reward(before: PixelObservation, after: PixelObservation, motion: dict[str, Any]) -> float:
    """0.5 an object taken away, plus 0.5 if that revealed at least REVEALED_CELLS more target cells."""
    if not motion.get("removed"):
        return 0.0
    revealed = int(after.target.sum()) - int(before.target.sum()) >= REVEALED_CELLS
    return 0.5 + (0.5 if revealed else 0.0)


def low_level_reward(action: PixelAction, before: PixelObservation, after: PixelObservation,
                     motion: dict[str, Any], target_id: int) -> float:
    """The reward of the branch that acted."""
    if action.primitive == "grasp":
        return grasp_reward(action, before, motion, target_id)
    if action.primitive == "push":
        return push_reward(action, before, after)
    return remove_reward(before, after, motion)
