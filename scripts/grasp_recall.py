"""Detector recall: of visible targets some executable grasp lifts, the share the detector proposes a lifting grasp for.

Usage: python scripts/grasp_recall.py [--scenes 25] [--suite-seed 5] [--objects 5,10,15,20] [--max-candidates 8]
For the first view of each scene whose target is at least half visible, a dense set of top-down
grasps is sampled from the simulator's own knowledge of the target (its mesh: centre, top, extent
along 12 closing angles, three depths, three offsets) and each is executed from the same saved
state: the target is liftable if one lifts it. The detector's target candidates (best first, up to
--max-candidates) are executed likewise. Recall = liftable targets with a lifting detector candidate
/ liftable targets. Run it on a suite no choice is made on.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from envs.objects import builtin_catalogue  # noqa: E402
from envs.primitives import attempt_grasp  # noqa: E402
from envs.scenes import SceneSpec, build_scene  # noqa: E402
from envs.world import World  # noqa: E402
from perception.grasps import GraspDetector  # noqa: E402

MAX_WIDTH = 0.08


def sampled_grasps(world: World, object_id: int) -> list[tuple[np.ndarray, float]]:
    """(pose, width) of top-down grasps spread over the object's footprint, from its true mesh."""
    vertices = world.camera.world_meshes({world.objects[object_id].body: object_id})[0].vertices
    centre, top = vertices[:, :2].mean(axis=0), float(vertices[:, 2].max())
    grasps = []
    for angle in np.radians(np.arange(0.0, 180.0, 15.0)):
        closing = np.array([np.cos(angle), np.sin(angle), 0.0])
        across = np.array([-np.sin(angle), np.cos(angle), 0.0])
        extent = np.ptp(vertices[:, :2] @ closing[:2])
        if extent + 0.01 > MAX_WIDTH:
            continue
        depth_span = np.ptp(vertices[:, :2] @ across[:2])
        for offset in (0.0, -0.25 * depth_span, 0.25 * depth_span):
            for depth in (0.01, 0.02, 0.035):
                pose = np.eye(4)
                pose[:3, 0], pose[:3, 2] = closing, [0.0, 0.0, -1.0]
                pose[:3, 1] = np.cross(pose[:3, 2], pose[:3, 0])
                z = max(top - min(depth, 0.5 * top), 0.012)
                pose[:3, 3] = [*(centre + offset * across[:2]), z]
                grasps.append((pose, min(extent + 0.01, MAX_WIDTH)))
    return grasps


def lifts_any(world: World, state: int, object_id: int, grasps: list[tuple[np.ndarray, float]]) -> bool:
    for pose, width in grasps:
        world.sim.client.restoreState(state)
        lifted, _ = attempt_grasp(world, pose, width)
        if lifted == object_id:
            return True
    return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=25)
    parser.add_argument("--suite-seed", type=int, default=5)
    parser.add_argument("--objects", default="5,10,15,20")
    parser.add_argument("--max-candidates", type=int, default=8)
    parser.add_argument("--scorer", default="analytic")
    args = parser.parse_args()
    catalogue, world, detector = builtin_catalogue(), World(), GraspDetector(scorer=args.scorer)
    print(f"{'objects':>7} {'visible':>7} {'liftable':>8} {'proposed':>8} {'recall':>7} {'top-1 lifts':>11}")
    for n in (int(x) for x in args.objects.split(",")):
        visible = liftable = found = top1 = 0
        for scene in range(args.scenes):
            info = build_scene(world, SceneSpec(n, scene, args.suite_seed), catalogue)
            if info.visible_fraction[info.target_id] < 0.5:
                continue
            visible += 1
            state = world.sim.client.saveState()
            if not lifts_any(world, state, info.target_id, sampled_grasps(world, info.target_id)):
                world.sim.client.removeState(state)
                continue
            liftable += 1
            world.sim.client.restoreState(state)
            world.look_from(info.initial_view)
            candidates = [g for g in detector.detect(world.observe(), only=(info.target_id,))][:args.max_candidates]
            outcomes = [lifts_any(world, state, info.target_id, [(g.pose, g.width)]) for g in candidates]
            found += any(outcomes)
            top1 += bool(outcomes and outcomes[0])
            world.sim.client.removeState(state)
        recall = found / liftable if liftable else float("nan")
        print(f"{n:>7} {visible:>7} {liftable:>8} {found:>8} {recall:>7.0%} {top1:>11}")
    world.close()


if __name__ == "__main__":
    main()
