"""Scene snapshots: a scene plays the same built, read back from a folder, or kept in memory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from envs.mechanical_search_env import MechanicalSearchEnv
from envs.scene_cache import SceneCache, default_cache_folder
from envs.scenes import SceneSpec

SIZE = (160, 120)
ACTIONS = np.array([[-0.8, 0.1, -0.1, 0.3, 0.2, 0.9], [0.0, -0.2, 0.1, -0.5, 0.1, 0.5]], dtype=np.float32)


def play(cache, objects: int = 5, scene: int = 2) -> list:
    """The first observation and two steps' rewards, poses and depth images of one scene."""
    env = MechanicalSearchEnv(num_objects=objects, suite_seed=3, image_size=SIZE, scene_cache=cache)
    try:
        obs, info = env.reset(options={"scene_index": scene})
        out = [obs["depth"], obs["instance"], info["target_id"], info["target_visible_fraction"]]
        for action in ACTIONS:
            obs, reward, terminated, truncated, info = env.step(action)
            poses = [env.world.object_pose(i) for i in sorted(env.world.objects)]
            out += [obs["depth"], reward, terminated, truncated, poses]
        return out
    finally:
        env.close()


def same(a: list, b: list) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b, strict=True))


def test_a_scene_plays_the_same_built_read_back_or_in_memory(tmp_path):
    built = play(tmp_path)  # empty folder: built, written, then spawned from the snapshot
    assert len(list(tmp_path.glob("5-2-3-*.json"))) == 1
    read_back = play(tmp_path)
    in_memory = play(None)
    assert same(built, read_back)
    assert same(built, in_memory)


def test_a_torn_or_foreign_snapshot_is_rebuilt(tmp_path):
    reference = play(None, scene=4)
    env = MechanicalSearchEnv(num_objects=5, suite_seed=3, image_size=SIZE, scene_cache=tmp_path)
    path = env.scene_cache.path(SceneSpec(5, 4, 3))
    env.close()
    path.write_text('{"version": 1, "key": "')  # a torn write
    assert same(play(tmp_path, scene=4), reference)
    assert json.loads(path.read_text())["key"] == env.scene_cache.key(SceneSpec(5, 4, 3))
    data = json.loads(path.read_text())
    data["key"] = "0" * 64  # another catalogue's or another commit's
    path.write_text(json.dumps(data))
    assert same(play(tmp_path, scene=4), reference)


def test_the_key_covers_the_scene_and_the_catalogue(catalogue):
    cache = SceneCache(None, catalogue)
    keys = {cache.key(SceneSpec(5, 0, 0)), cache.key(SceneSpec(5, 1, 0)), cache.key(SceneSpec(5, 0, 1)),
            cache.key(SceneSpec(6, 0, 0)), cache.key(SceneSpec(5, 0, 0, "mustard_bottle"))}
    assert len(keys) == 5
    fewer = dict(list(catalogue.items())[:-1])
    assert SceneCache(None, fewer).key(SceneSpec(5, 0, 0)) != cache.key(SceneSpec(5, 0, 0))


@pytest.mark.parametrize("setting, expected", [("off", None), ("", None), ("/some/where", "/some/where")])
def test_the_cache_folder_comes_from_the_environment(monkeypatch, setting, expected):
    monkeypatch.setenv("XPGRL_SCENE_CACHE", setting)
    folder = default_cache_folder()
    assert (None if folder is None else str(folder)) == expected


def test_an_unwritable_folder_still_plays_the_scene(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert same(play(blocker / "cache", scene=1), play(None, scene=1))
