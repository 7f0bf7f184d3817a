"""What the perception pipeline makes of one frame, as pictures and data, for people to check.

Writes the object depth map, the target mask, the best grasp candidates drawn on the RGB image
(target green, occluders orange, others grey) and every next-best-view candidate's virtual view
rendered from the TSDF with its predicted target grasp quality (the chosen one framed green).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.frame import Frame
from perception.grasps import GraspDetector
from perception.nbv import candidate_views, next_best_view
from perception.occlusion import target_and_occluder_scores, target_quality
from perception.odm import object_depth_map
from perception.pictures import contact_sheet, draw_grasps, instance_colour, mask_image, write_png
from perception.tsdf import TargetTSDF

NBV_VIEW_SIZE = (160, 120)


def write_perception_pictures(frame: Frame, out: Path, detector: GraspDetector | None = None) -> dict:
    """Write odm.png, target_mask.png, grasps.png and nbv.png into `out`; return the numbers behind them."""
    detector = detector or GraspDetector()
    grasps, blockers = detector.detect_with_blockers(frame)
    summary = target_and_occluder_scores(grasps, frame, detector=detector,
                                         blockers=blockers.get(frame.target_id, set()))
    write_png(out / "odm.png", object_depth_map(frame))
    write_png(out / "target_mask.png", mask_image(frame.target_mask()))
    write_png(out / "grasps.png", draw_grasps(frame, grasps, summary.occluder_ids))
    # Next-best view from the map of this one frame.
    tsdf = TargetTSDF()
    tsdf.integrate(frame)
    candidates = candidate_views(tsdf.target_centroid(), frame.camera_position())
    small = frame.intrinsics.scaled(*NBV_VIEW_SIZE)
    nbv = next_best_view(tsdf, candidates, lambda view: target_quality(view, view.target_id, detector),
                         frame.cam_to_world, frame.intrinsics, frame.target_id, render_size=NBV_VIEW_SIZE)
    views = [instance_colour(tsdf.render(pose, small, frame.target_id).instance, frame.target_id)
             for pose in candidates]
    captions = [f"#{i} Q={q:.2f} gain={g:.2f}" for i, (q, g) in enumerate(zip(nbv.scores, nbv.info_gain))]
    write_png(out / "nbv.png", contact_sheet(views, captions, highlight=nbv.index if nbv.pose is not None else None))

    def grasp_data(grasp) -> dict | None:
        if grasp is None:
            return None
        return {"object_id": grasp.object_id, "score": round(float(grasp.score), 4),
                "width": round(float(grasp.width), 4), "pose": np.round(grasp.pose, 5).tolist()}

    return {
        "q_target": round(float(summary.q_target), 4), "q_occlude": round(float(summary.q_occlude), 4),
        "occluders": summary.occluder_ids, "target_visible_px": summary.target_visible_px,
        "candidates": len(grasps), "best_target_grasp": grasp_data(summary.best_target),
        "best_occluder_grasp": grasp_data(summary.best_occluder),
        "nbv": {"chosen": int(nbv.index), "score": round(float(nbv.score), 4),
                "scores": np.round(nbv.scores, 4).tolist(), "info_gain": np.round(nbv.info_gain, 4).tolist()},
    }
