"""Next-best view: render the fused TSDF from candidate camera poses and keep the one whose virtual view
predicts the best target grasp (the paper's appendix "Next-best-view Strategy").

Reach model: the hand is floating, as in VGN / active_grasp, so any orientation is reachable and
only the camera position is limited — to heights z in REACH_Z (above the clutter, under the arm's
useful ceiling) and to a horizontal distance of at most `perception.task.REACH_RADIUS` from the
workspace centre. Camera motion is measured as the straight-line distance between positions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from perception.frame import CameraIntrinsics, Frame, ring_view
from perception.profiling import timed
from perception.task import REACH_RADIUS, WORKSPACE_CENTRE
from perception.tsdf import TargetTSDF

REACH_Z = (0.2, 0.9)
"""Reachable camera heights, metres."""

MIN_MOVE = 0.05
"""Candidates closer than this to the current camera are dropped: a view that moves nowhere."""

SCORE_TIE = 1e-6
"""Scores within this of the best count as tied."""


@dataclass(frozen=True)
class NBVResult:
    """The chosen view and what every candidate scored (for pictures and explanations)."""

    pose: np.ndarray | None
    """4x4 cam_to_world of the chosen view; None when there was no candidate (infeasible)."""
    score: float
    """Its predicted target grasp quality (Q_target); 0 when there is no pose."""
    index: int
    """Its index in the candidate list; -1 when there is no pose."""
    scores: np.ndarray
    """Q_target of each candidate's virtual view."""
    info_gain: np.ndarray
    """Fraction of each candidate's rays that end in unobserved space inside the workspace."""
    motion: np.ndarray
    """Distance from the current camera position to each candidate's, metres."""
    candidates: tuple[np.ndarray, ...] = ()
    """The candidate poses (4x4 cam_to_world) the scores are of, in order."""


def candidate_views(center: np.ndarray | None, current_position: np.ndarray | None, n_azimuth: int = 8,
                    elevations_deg: Sequence[float] = (35.0, 55.0, 75.0), radius: float = 0.5,
                    ) -> list[np.ndarray]:
    """Reachable cam_to_world poses on a sphere of `radius` around `center`, each looking at it.

    `center` is the target's estimated position (e.g. `TargetTSDF.target_centroid()`); None means
    the workspace centre (the target never seen). Poses within MIN_MOVE of `current_position` (if given)
    are dropped.
    """
    center = np.asarray(WORKSPACE_CENTRE if center is None else center, dtype=np.float64)
    poses = []
    for elevation in np.radians(np.asarray(elevations_deg, dtype=np.float64)):
        for azimuth in np.linspace(0.0, 2.0 * np.pi, n_azimuth, endpoint=False):
            pose = ring_view(center, azimuth, elevation, radius)
            eye = pose[:3, 3]
            reachable = REACH_Z[0] <= eye[2] <= REACH_Z[1] and np.hypot(eye[0], eye[1]) <= REACH_RADIUS
            moves = current_position is None or np.linalg.norm(eye - current_position) >= MIN_MOVE
            if reachable and moves:
                poses.append(pose)
    return poses


@timed("next-best view (renders and scores)", absorb=True)
def next_best_view(tsdf: TargetTSDF, candidates: Sequence[np.ndarray], score_fn: Callable[[Frame], float],
                   current_pose: np.ndarray | None, intrinsics: CameraIntrinsics, target_id: int,
                   render_size: tuple[int, int] = (160, 120), gain_tie: float = 0.005) -> NBVResult:
    """Pick the candidate whose virtual view `score_fn` (the grasp scorer's Q_target) rates highest.

    Each candidate is rendered from the TSDF at `render_size` (width, height). Ties (scores within
    SCORE_TIE, e.g. all 0 while the target is unseen) go to the larger information gain — the
    fraction of the view's rays that end in unobserved space inside the workspace (see
    `TargetTSDF.render`), gains within `gain_tie` counting as equal — and then to the shorter camera
    motion. No candidates gives a result with pose None.
    """
    n = len(candidates)
    if n == 0:
        empty = np.zeros(0)
        return NBVResult(pose=None, score=0.0, index=-1, scores=empty, info_gain=empty, motion=empty)
    small = intrinsics.scaled(*render_size)
    scores, gains = np.zeros(n), np.zeros(n)
    for i, pose in enumerate(candidates):
        view = tsdf.render(pose, small, target_id)
        scores[i] = float(score_fn(view))
        gains[i] = float(view.meta["unobserved"].mean())
    positions = np.array([np.asarray(pose)[:3, 3] for pose in candidates])
    motion = (np.linalg.norm(positions - np.asarray(current_pose)[:3, 3], axis=1) if current_pose is not None
              else np.zeros(n))
    # Lexicographic choice: best score, then (among ties) best gain, then least motion.
    tied = scores >= scores.max() - SCORE_TIE
    tied &= gains >= gains[tied].max() - gain_tie
    index = int(np.flatnonzero(tied)[np.argmin(motion[tied])])
    return NBVResult(pose=np.asarray(candidates[index], dtype=np.float64).copy(), score=float(scores[index]),
                     index=index, scores=scores, info_gain=gains, motion=motion,
                     candidates=tuple(np.asarray(pose, dtype=np.float64) for pose in candidates))
