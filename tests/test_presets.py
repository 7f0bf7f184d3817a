"""The paper's real-world scenes as presets: each builds the scene it claims."""

from __future__ import annotations

import numpy as np
import pytest

from envs.presets import PRESET_OBJECTS, PRESET_REPEATS, PRESET_SUITE_SEEDS, PRESETS, build_preset, preset_name
from envs.scenes import OCCLUDED_BELOW, SceneSpec, visible_fractions
from envs.simulation import WORKSPACE_HALF_EXTENT


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_repeat_has_nine_objects_in_the_workspace_and_a_hidden_target(world, catalogue, name):
    preset = PRESETS[name]
    views = []
    for repeat in range(PRESET_REPEATS):
        info = build_preset(world, preset, repeat, catalogue)
        assert len(world.objects) == PRESET_OBJECTS and info.target_name == preset.target
        assert info.spec == SceneSpec(PRESET_OBJECTS, repeat, PRESET_SUITE_SEEDS[name], preset.target)
        for i in world.objects:
            assert np.abs(world.object_pose(i)[:2, 3]).max() <= WORKSPACE_HALF_EXTENT
        seen = info.visible_fraction[info.target_id]
        if preset.hidden == "full":
            assert seen == 0.0, f"{name} repeat {repeat}: {seen:.2f} of the target visible"
        else:
            assert 0.1 < seen < OCCLUDED_BELOW, f"{name} repeat {repeat}: {seen:.2f} of the target visible"
        views.append(info.initial_view)
    assert len({v.tobytes() for v in views}) == PRESET_REPEATS  # the repeats differ


def test_scene_4_hides_the_banana_behind_the_sugar_box(world, catalogue):
    info = build_preset(world, PRESETS["paper-scene-4"], 0, catalogue)
    sugar_box = next(o.object_id for o in info.objects if o.name == "sugar_box")
    others = tuple(i for i in world.objects if i != sugar_box)
    world.remove(sugar_box)
    # Without the sugar box, most of the banana shows.
    assert visible_fractions(world)[info.target_id] > info.visible_fraction[info.target_id] + 0.3
    assert set(others) == set(world.objects)


def test_the_same_repeat_is_the_same_scene(world, catalogue):
    a = build_preset(world, PRESETS["paper-scene-1"], 2, catalogue)
    poses_a = np.stack([world.object_pose(i) for i in sorted(world.objects)])
    b = build_preset(world, PRESETS["paper-scene-1"], 2, catalogue)
    assert np.array_equal(poses_a, np.stack([world.object_pose(i) for i in sorted(world.objects)]))
    assert np.array_equal(a.initial_view, b.initial_view)


def test_preset_seeds_are_reserved_and_the_env_builds_them():
    from envs.mechanical_search_env import MechanicalSearchEnv

    assert preset_name(PRESET_SUITE_SEEDS["paper-scene-3"]) == "paper-scene-3" and preset_name(0) is None
    env = MechanicalSearchEnv(num_objects=PRESET_OBJECTS, suite_seed=PRESET_SUITE_SEEDS["paper-scene-3"],
                              image_size=(160, 120))
    try:
        _, info = env.reset(options={"scene_index": 1})
        assert info["target_name"] == "potted_meat_can" and info["target_visible_fraction"] == 0.0
        with pytest.raises(ValueError, match="has 9 objects, not 5"):
            env.reset(options={"num_objects": 5, "scene_index": 0})
    finally:
        env.close()
