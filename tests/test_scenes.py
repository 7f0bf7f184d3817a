"""Seeded scenes: reproducible, inside the workspace, with an occluded target."""

from __future__ import annotations

import numpy as np
import pytest

from envs.scenes import OCCLUDED_BELOW, SceneSpec, build_scene
from envs.simulation import WORKSPACE_HALF_EXTENT
from envs.world import World


def _poses(world: World) -> np.ndarray:
    return np.stack([world.object_pose(i) for i in sorted(world.objects)])


def test_same_triple_same_scene(catalogue):
    a, b = World(), World()
    try:
        info_a = build_scene(a, SceneSpec(8, 5, 2), catalogue)
        info_b = build_scene(b, SceneSpec(8, 5, 2), catalogue)
        assert [o.name for o in info_a.objects] == [o.name for o in info_b.objects]
        assert np.array_equal(_poses(a), _poses(b))
        assert info_a.target_id == info_b.target_id
        assert np.array_equal(info_a.initial_view, info_b.initial_view)
        build_scene(b, SceneSpec(8, 6, 2), catalogue)
        assert not np.allclose(_poses(a)[:, :3, 3], _poses(b)[:, :3, 3])
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("num_objects", [5, 20])
def test_objects_settle_inside_the_workspace(world, catalogue, num_objects):
    info = build_scene(world, SceneSpec(num_objects, 0, 0), catalogue)
    assert len(world.objects) == num_objects == len(info.objects)
    for i in world.objects:
        x, y, z = world.object_pose(i)[:3, 3]
        assert max(abs(x), abs(y)) <= WORKSPACE_HALF_EXTENT + 0.01
        assert -0.01 < z < 0.4
        assert world.lowest_point(i) > -0.01
    speeds = [np.linalg.norm(world.sim.client.getBaseVelocity(b)[0]) for b in world.bodies()]
    assert max(speeds) < 0.05


def test_target_is_occluded_from_the_first_view(world, catalogue):
    hidden = 0
    for scene in range(4):
        info = build_scene(world, SceneSpec(10, scene, 0), catalogue)
        hidden += info.visible_fraction[info.target_id] < OCCLUDED_BELOW
        names = [o.name for o in info.objects]
        assert names.count(info.target_name) == 1
    assert hidden == 4


@pytest.mark.parametrize("num_objects", [3, 5])
def test_sparse_piles_hide_the_target_too(world, catalogue, num_objects):
    # Before aimed views and denser redraws, 41 % of 5-object targets were at least 90 % visible.
    for scene in range(8):
        info = build_scene(world, SceneSpec(num_objects, scene, 11), catalogue)
        assert info.visible_fraction[info.target_id] < OCCLUDED_BELOW, f"scene {scene}"


def test_an_aimed_view_looks_at_the_target_from_behind_a_neighbour(world, catalogue):
    from envs.scenes import _aimed_views

    world.add(catalogue["tomato_soup_can"], (0.0, 0.0, 0.06))
    world.add(catalogue["cracker_box"], (0.12, 0.0, 0.11))
    world.sim.settle(world.bodies())
    view = _aimed_views(world, np.random.default_rng(0), [1])[0]
    eye, axis = view[:3, 3], view[:3, 2]
    assert eye[0] > 0.3 and abs(eye[1]) < 0.005  # beyond the box, on the line through both objects
    to_target = world.object_pose(1)[:3, 3] - eye
    assert np.allclose(axis, to_target / np.linalg.norm(to_target))


def test_named_target(world, catalogue):
    info = build_scene(world, SceneSpec(6, 1, 0, target="banana"), catalogue)
    assert info.target_name == "banana"
    assert world.objects[info.target_id].name == "banana"


@pytest.mark.parametrize("spec, message", [
    (SceneSpec(0, 0), "between 1 and"), (SceneSpec(500, 0), "between 1 and"),
    (SceneSpec(5, -1), "scene index"), (SceneSpec(5, 0, -3), "suite seed"),
    (SceneSpec(5, 0, 0, target="unicorn"), "unknown target"),
])
def test_bad_specs(catalogue, spec, message):
    with pytest.raises(ValueError, match=message):
        spec.validate(catalogue)


def test_random_targets_fit_the_hand(world, catalogue):
    from envs.scenes import GRASPABLE_WIDTH, top_down_width

    for scene in range(6):
        info = build_scene(world, SceneSpec(12, scene, 3), catalogue)
        assert top_down_width(world, info.target_id) <= GRASPABLE_WIDTH


def test_top_down_width_of_a_lying_box(world, catalogue):
    from envs.scenes import top_down_width

    standing = world.add(catalogue["sugar_box"], (0.2, 0.0, 0.1))  # upright: a 38 x 89 mm footprint
    half = np.sqrt(0.5)
    lying = world.add(catalogue["sugar_box"], (-0.1, 0.0, 0.03), (0.0, half, 0.0, half))  # on its broad face
    assert abs(top_down_width(world, standing) - 0.038) < 0.003
    assert abs(top_down_width(world, lying) - 0.089) < 0.003
