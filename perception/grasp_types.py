"""Parallel-jaw grasps and the hand geometry that both the simulator and the grasp scorer use.

Grasp frame (a 4x4 pose in the world): the origin is the tool centre point (TCP), midway between
the finger pads; +z is the approach direction (palm towards fingertips, e.g. straight down for a
top grasp); +x is the closing axis (the line joining the two fingertips); y = z × x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PREGRASP_DISTANCE = 0.08
"""How far back along the approach a grasp starts (the simulator's pre-grasp, the detector's palm sweep)."""


@dataclass(frozen=True)
class GripperGeometry:
    """A Franka-Panda-like hand, in the grasp frame. All lengths in metres."""

    max_width: float = 0.08
    """Largest opening between the finger pads."""
    finger_length: float = 0.05
    """Finger extent along the approach axis, from the palm face to the tip."""
    finger_thickness: float = 0.012
    """Finger size along the closing axis."""
    finger_depth: float = 0.02
    """Finger size along y."""
    tcp_from_tip: float = 0.015
    """How far the TCP sits behind the fingertips (the pads close around it)."""
    palm_size: tuple[float, float, float] = (0.2, 0.06, 0.04)
    """Palm box extents along x (closing axis), y and z (approach axis)."""

    @property
    def palm_face_z(self) -> float:
        """z of the palm face (where the fingers start), in the grasp frame."""
        return self.tcp_from_tip - self.finger_length

    def finger_boxes(self, width: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """(centre, half extents) of the two fingers at opening `width`, in the grasp frame."""
        half = np.array([self.finger_thickness / 2, self.finger_depth / 2, self.finger_length / 2])
        zc = self.tcp_from_tip - self.finger_length / 2
        xs = width / 2 + self.finger_thickness / 2
        return [(np.array([-xs, 0.0, zc]), half), (np.array([xs, 0.0, zc]), half)]

    def palm_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre, half extents) of the palm, in the grasp frame."""
        half = np.asarray(self.palm_size) / 2
        return np.array([0.0, 0.0, self.palm_face_z - half[2]]), half


PANDA_HAND = GripperGeometry()


@dataclass(frozen=True)
class Grasp:
    """A scored parallel-jaw grasp candidate on one object."""

    pose: np.ndarray
    """4x4 grasp frame in the world (see the module docstring)."""
    width: float
    """Opening to close from, metres (at most the hand's max width)."""
    score: float
    """Predicted probability that executing it lifts `object_id`, in [0, 1]."""
    object_id: int
    """Instance id of the object it grasps."""
    details: dict = field(default_factory=dict, compare=False)
    """Score components, for explanations and calibration."""

    @property
    def position(self) -> np.ndarray:
        return self.pose[:3, 3]

    @property
    def approach(self) -> np.ndarray:
        return self.pose[:3, 2]

    @property
    def closing_axis(self) -> np.ndarray:
        return self.pose[:3, 0]
