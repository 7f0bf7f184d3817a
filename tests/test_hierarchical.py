"""HPL (`agents.pixelwise.hierarchical`): its grasps are the pretrained planner's, its high level picks only actions
with a candidate, only its push map learns at test time, an old checkpoint is refused in one line, a short run trains."""

from __future__ import annotations

import json
from itertools import product

import numpy as np
import pytest
import safetensors.numpy
import torch
from heightmaps import box_and_target

from agents.common.checkpoint import CheckpointError
from agents.common.module_checkpoint import REPLAY, save_modules
from agents.pixelwise.actions import top_down_pose
from agents.pixelwise.base import Exploration
from agents.pixelwise.hierarchical import ACTIONS, FEATURES, HierarchicalAgent, summary_features
from agents.pixelwise.networks import build_network
from agents.pixelwise.observation import cell_of
from agents.runners.offpolicy import Validation, train_offpolicy
from agents.thresholds.priority import PriorityPerception, candidate_scores
from envs.primitives import GraspCommand, RemoveCommand
from perception.grasp_scoring import DEFAULT_SCORER
from perception.grasp_types import Grasp
from perception.occlusion import GraspSummary
from xpgrl_cli.app import main

OBJECTS, SUITE_SEED, IMAGE_SIZE = 5, 1, (320, 240)
"""Validation suite 1 at 5 objects: scene 0's target has a planner candidate and no occluder has; scene 4 the reverse."""


_observation = box_and_target


def _prefer(agent: HierarchicalAgent, action: str) -> None:
    """Hand-set high level: Q 1 for `action`, 0 for the others, whatever the input."""
    last = agent.networks["high_level"].mlp[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[ACTIONS.index(action)] = 1.0


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    return exit_info.value.code, captured.out, captured.err


@pytest.fixture(scope="module")
def env():
    from envs.mechanical_search_env import MechanicalSearchEnv

    made = MechanicalSearchEnv(num_objects=OBJECTS, suite_seed=SUITE_SEED, image_size=IMAGE_SIZE)
    yield made
    made.close()


@pytest.mark.parametrize("action, scene, best, kind", [("grasp", 0, "best_target", GraspCommand),
                                                        ("remove", 4, "best_occluder", RemoveCommand)])
def test_grasps_and_removals_are_the_planners_best_candidates(env, monkeypatch, action, scene, best, kind):
    agent = HierarchicalAgent(untrained=True)
    _prefer(agent, action)
    wrapped = agent.wrap(env)
    agent.begin_episode(0)
    wrapped.reset(options={"num_objects": OBJECTS, "scene_index": scene})
    reference = PriorityPerception(use_nbv=False, scorer=DEFAULT_SCORER).reset(env.frame())  # on the same frame
    grasp = getattr(reference, best)
    assert grasp is not None
    executed = []
    step = env.step
    monkeypatch.setattr(env, "step", lambda command: (executed.append(command), step(command))[1])
    chosen, decision = agent.decide(wrapped.last)
    assert ACTIONS[chosen[0]] == action and decision["scorer"] == DEFAULT_SCORER
    assert (decision["q_target"], decision["q_occlude"]) == tuple(0.0 if s is None else s for s in candidate_scores(reference))
    _, _, _, _, info = wrapped.step(chosen)
    (command,) = executed
    assert isinstance(command, kind) and np.array_equal(command.pose, grasp.pose) and command.width == grasp.width
    assert info["decision"]["acted_on"] == grasp.object_id
    assert info["decision"]["pixel"] == "{} {}".format(*cell_of(*grasp.pose[:2, 3]))
    if action == "grasp":
        assert grasp.object_id == env.scene.target_id
    else:
        assert command.object_id == grasp.object_id and info["decision"]["acted_on_reason"]


def test_a_failed_grasp_that_moved_nothing_is_not_planned_again(env):
    agent = HierarchicalAgent(untrained=True)
    env.reset(options={"num_objects": OBJECTS, "scene_index": 0})
    frame = env.frame()
    agent.planner.start(frame)
    first = agent.planner.plan("grasp")
    assert first is not None and first.acted_on == env.scene.target_id
    nothing = {"motion": {"succeeded": False, "displaced": (), "removed": (), "lost": ()}}
    agent.planner.after(first.command, nothing, frame)  # the same scene: the grasp failed and moved nothing
    assert [object_id for object_id, _ in agent.planner.perception.failed_grasps] == [first.acted_on]
    again = agent.planner.plan("grasp")
    assert again is not None and not np.array_equal(again.command.pose, first.command.pose)
    agent.begin_episode(1)  # a new episode forgets it
    assert not agent.planner.perception.failed_grasps and agent.planner.summary is None


def _summary(target: bool, occluder: bool) -> GraspSummary:
    """Candidates on the target (object 2) and on an occluder (object 1), or none."""
    def grasp(object_id: int, score: float) -> Grasp:
        return Grasp(top_down_pose(0.0, 0.0, 0.05, 0.0), 0.05, score, object_id)

    return GraspSummary(0.8 * target, 0.6 * occluder, grasp(2, 0.8) if target else None, grasp(1, 0.6) if occluder else None)


@pytest.mark.parametrize("preferred", ACTIONS)
def test_the_high_level_never_picks_an_action_without_a_candidate(preferred):
    agent = HierarchicalAgent(untrained=True)
    _prefer(agent, preferred)
    rng = np.random.default_rng(0)
    for target, occluder in product((False, True), repeat=2):
        agent.planner.perception.summary = _summary(target, occluder)
        can = {"push": True, "grasp": target, "remove": occluder}
        action, decision = agent.decide(_observation())
        assert ACTIONS[action[0]] == (preferred if can[preferred] else "push")  # ties go to push, always available
        assert (decision["q_grasp"] is None) != target and (decision["q_move"] is None) != occluder
        if not all(can.values()):
            assert "no candidate" in decision["why"]
        explored = {ACTIONS[agent.decide(_observation(), Exploration(1.0, rng, 0))[0][0]] for _ in range(40)}
        assert explored == {a for a, ok in can.items() if ok}  # exploring draws among the available actions only
    agent.planner.clear()  # no frame seen: push alone
    assert ACTIONS[agent.decide(_observation())[0][0]] == "push"


def test_summary_features_flag_the_missing_candidates():
    features = summary_features(_observation(), 0.25, (0.7, None))
    named = dict(zip(FEATURES, features.tolist()))
    assert named["q_push"] == 0.25 and named["q_target"] == pytest.approx(0.7) and named["has_target_grasp"] == 1.0
    assert named["q_occlude"] == 0.0 and named["has_occluder_grasp"] == 0.0
    assert named["target_seen"] == 1.0 and named["target_cells"] == pytest.approx(36 / 50) and named["observed"] == 1.0


def test_only_the_push_map_learns_at_test_time_and_the_next_episode_starts_again():
    agent = HierarchicalAgent(untrained=True)
    agent.begin_episode(7)
    still = _observation()
    before = agent.q_maps(still)
    high = {k: v.clone() for k, v in agent.networks["high_level"].state_dict().items()}
    push, _ = agent.decide(still)
    assert ACTIONS[push[0]] == "push"
    info = {"motion": {"lifted": None, "removed": (), "displaced": ()}, "target_id": 2}
    assert agent.observe(still, push, still, -1.0, info, False) > 0
    learned = agent.q_maps(still)
    assert not np.array_equal(learned, before)
    assert all(torch.equal(v, high[k]) for k, v in agent.networks["high_level"].state_dict().items())
    grasp = np.array([ACTIONS.index("grasp"), 0, 52, 52])  # a planned grasp that moved nothing: nothing to learn
    assert agent.observe(still, grasp, still, -1.0, info, False) is None
    np.testing.assert_array_equal(agent.q_maps(still), learned)
    assert agent.no_change == {"push": 1, "grasp": 1, "remove": 0}
    agent.begin_episode(8)
    np.testing.assert_array_equal(agent.q_maps(still), before)
    assert not any(agent.no_change.values())


OLD_NETWORKS = {"qmap": {"class": "TwoStreamQNet", "kwargs": {"width": 48, "hidden": 32, "branches": 2}},
                "high_level": {"class": "HighLevelQNet", "kwargs": {"features": 7, "primitives": 2}}}
"""What HPL's checkpoints held before its grasps came from the planner (push and grasp Q-maps, a 2-way high level)."""


def test_an_old_checkpoint_is_refused_in_one_line(tmp_path, capsys):
    folder = save_modules(tmp_path / "old", "hierarchical", {n: build_network(c) for n, c in OLD_NETWORKS.items()},
                          OLD_NETWORKS, {"primitives": ["push", "grasp"]}, {"steps": 1800})
    with pytest.raises(CheckpointError) as error:
        HierarchicalAgent(checkpoint=folder)
    message = str(error.value)
    assert len(message.splitlines()) == 1 and "branches=2" in message and "branches=1" in message
    assert "xpgrl train --agent hierarchical" in message
    code, _, err = _cli(["eval", "--agent", "hierarchical", "--checkpoint", str(folder), "--objects", "3", "--scenes", "1",
                         "--workers", "1", "--out", str(tmp_path / "eval"), "--no-progress"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "branches=2" in err and "Traceback" not in err


def test_the_shipped_checkpoint_is_todays_design_and_the_agent_is_ready(capsys):
    """The retraining's HPL (d2b15b4) ships: one push branch, a three-way high level, grasps planned."""
    from agents.registry import SHIPPED_CHECKPOINTS

    code, out, _ = _cli(["agents"], capsys)
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("hierarchical"))
    assert "needs checkpoint" not in line
    config = json.loads((SHIPPED_CHECKPOINTS / "hierarchical" / "config.json").read_text())
    assert config["networks"]["qmap"]["kwargs"]["branches"] == 1
    assert config["networks"]["high_level"]["kwargs"]["primitives"] == len(ACTIONS)
    assert config["settings"]["planned"] == ["grasp", "remove"]
    assert HierarchicalAgent().checkpoint.config["agent"] == "hierarchical"  # loads by default, without pickle


def test_a_short_run_trains_resumes_and_records_its_scorer(tmp_path):
    out = tmp_path / "run"
    tiny = dict(num_objects=(3,), env_options={"image_size": (160, 120)}, validation=Validation(0, (5,), 0))
    first = train_offpolicy("hierarchical", 2, 0, out, checkpoint_every=1, **tiny)
    second = train_offpolicy("hierarchical", 4, 0, out, checkpoint_every=1, **tiny)
    assert (first.steps_done, second.steps_done, second.resumed_from) == (2, 4, 2)
    config = json.loads((out / "final" / "config.json").read_text())
    assert config["settings"]["perception"] == {"scorer": DEFAULT_SCORER}
    assert config["settings"]["planned"] == ["grasp", "remove"] and not config["settings"]["hindsight"]
    replay = safetensors.numpy.load_file(out / "checkpoints" / "step_000004" / REPLAY)
    actions = replay["high_level.column.branch"]
    assert len(actions) == 4  # a high-level row for every transition, across the resume
    assert len(replay["qmap.surprise"]) == int((actions == ACTIONS.index("push")).sum())  # push-map rows for pushes only
    assert replay["high_level.column.next_available"][:, 0].all()  # push is always available
    agent = HierarchicalAgent(checkpoint=out / "final")
    assert agent.scorer == DEFAULT_SCORER and agent.checkpoint.config["networks"] == HierarchicalAgent.network_configs()


def test_the_demo_explains_each_choice_and_draws_the_push_map(tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "demo"
    code, _, err = _cli(["demo", "--agent", "hierarchical", "--untrained", "--objects", str(OBJECTS), "--scene", "5",
                         "--suite-seed", str(SUITE_SEED), "--image-size", "320x240", "--out", str(out)], capsys)
    assert code == 0, err
    steps = json.loads((out / "demo.json").read_text())["steps"]
    assert steps and all(any(line.startswith("why: high level Q") and "planner: target" in line
                             for line in step["explanation"]) for step in steps)
    assert {step["scorer"] for step in steps} == {DEFAULT_SCORER}
    assert iio.imread(out / "demo.gif", index=None).shape[2] == 2 * 320 + 160  # the two cameras and the push map
