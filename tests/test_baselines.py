"""The three pixel-wise baselines: a few real training steps that save, resume, reload and predict identically;
each one's branch choice on hand-set inputs; `xpgrl eval` on two scenes each (HPL's own: tests/test_hierarchical.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import safetensors.numpy
import safetensors.torch
from heightmaps import box_and_target

from agents.common.checkpoint import CheckpointError
from agents.common.module_checkpoint import REPLAY, TRAINER, load_modules
from agents.pixelwise.mpgnet import CONFIDENT_GRASP, FREE_RING, GRASP_STAGE_STEPS, MPGNetAgent, heuristic
from agents.pixelwise.networks import build_network
from agents.pixelwise.vpg import TargetOrientedVPGAgent
from agents.registry import AGENTS, DECISION_FIELDS, INTERACTION_BUDGET, SHIPPED_CHECKPOINTS, agent_class, has_shipped_checkpoint
from agents.runners.offpolicy import Validation, train_offpolicy
from xpgrl_cli.app import main

BASELINES = tuple(name for name, entry in AGENTS.items() if entry.trainer == "offpolicy")
"""The pixel-wise baselines: every agent the off-policy trainer trains."""
SHIPPED_BASELINES = tuple(name for name in BASELINES if has_shipped_checkpoint(name))
"""Those with a checkpoint shipped (HPL's was removed when its networks changed; it is retrained later)."""
EVERY_STEP = {"hierarchical": "high_level"}
"""The network of an agent that learns from every transition, if not its Q-map (HPL's push map learns from pushes only)."""
TINY = dict(num_objects=(3,), env_options={"image_size": (160, 120)}, validation=Validation(every=0, scenes=0))
"""3 objects and a 160x120 camera: well under a second a step."""


_observation = box_and_target


@pytest.fixture(scope="module", params=BASELINES)
def run(request, tmp_path_factory) -> tuple[str, Path, object, object]:
    """3 steps, then the same run asked for 6: the second call resumes from the first's checkpoint."""
    name = request.param
    out = tmp_path_factory.mktemp(name) / "run"
    first = train_offpolicy(name, 3, 0, out, checkpoint_every=2, **TINY)
    second = train_offpolicy(name, 6, 0, out, checkpoint_every=2, **TINY)
    return name, out, first, second


def test_training_saves_resumes_and_reloads_identically(run):
    name, out, first, second = run
    assert (first.steps_done, first.resumed_from, second.steps_done, second.resumed_from) == (3, 0, 6, 3)
    newest = out / "checkpoints" / "step_000006"
    assert (newest / REPLAY).is_file() and (newest / TRAINER).is_file() and (newest / "qmap.optimizer.safetensors").is_file()
    assert not (out / "checkpoints" / "step_000003" / REPLAY).exists()  # only the newest keeps the training state
    assert json.loads((newest / TRAINER).read_text())["step"] == 6
    sessions = json.loads((out / "final" / "provenance.json").read_text())["sessions"]
    assert [(s["resumed_from"], s["steps"]) for s in sessions] == [(0, 3), (3, 6)]  # both sessions, in order
    replay = safetensors.numpy.load_file(newest / REPLAY)
    learner = EVERY_STEP.get(name, "qmap")
    assert len(replay[f"{learner}.surprise"]) >= 6  # every transition (VPG adds hindsight rows) survived the resume
    # final/ holds the same networks as the newest periodic checkpoint, and only what inference needs.
    final, periodic = (safetensors.torch.load_file(p / "weights.safetensors") for p in (out / "final", newest))
    assert final.keys() == periodic.keys() and all(final[k].equal(periodic[k]) for k in final)
    assert sorted(p.name for p in (out / "final").iterdir()) == ["config.json", "provenance.json", "weights.safetensors"]
    assert sum(p.stat().st_size for p in (out / "final").iterdir()) < 10 * 2**20
    # Training changed the weights, and two loads of final/ decide exactly alike.
    cls = agent_class(name)
    fresh = cls(untrained=True, seed=0)
    trained, again = cls(checkpoint=out / "final"), cls(checkpoint=out / "final")
    assert any(not p.equal(q) for p, q in zip(fresh.networks[learner].parameters(), trained.networks[learner].parameters()))
    observation = _observation()
    action, decision = trained.decide(observation)
    assert np.array_equal(again.decide(observation)[0], action) and again.explain() == decision
    assert np.array_equal(trained.q_maps(observation), again.q_maps(observation))
    provenance = json.loads((out / "final" / "provenance.json").read_text())
    assert provenance["steps"] == 6 and provenance["resumed_from"] == 3 and provenance["trainer"] == "offpolicy"


def test_the_run_folder_is_the_ppo_paths(run):
    name, out, _, _ = run
    config = json.loads((out / "config.json").read_text())
    assert config["agent"] == name and config["trainer"] == "offpolicy" and config["steps"] == 6
    assert len((out / "command.txt").read_text().splitlines()) == 2
    for session in ("from_000000", "from_000003"):
        logs = out / "logs" / session
        assert (logs / "progress.csv").is_file() and list(logs.glob("events.out.tfevents.*"))
    header = (out / "logs" / "from_000000" / "progress.csv").read_text().splitlines()[0]
    assert f"train/{EVERY_STEP.get(name, 'qmap')}_loss" in header and "rollout/epsilon" in header


def test_a_run_repeats_from_its_seed(tmp_path):
    a, b = (train_offpolicy("vpg", 4, 5, tmp_path / n, checkpoint_every=100, **TINY) for n in ("a", "b"))
    wa, wb = (safetensors.torch.load_file(r.final / "weights.safetensors") for r in (a, b))
    assert all(wa[k].equal(wb[k]) for k in wa)


def test_checkpoints_are_refused_for_the_wrong_agent_or_a_damaged_file(run, tmp_path):
    name, out, _, _ = run
    other = next(n for n in BASELINES if n != name)
    with pytest.raises(CheckpointError, match=f"is for agent '{name}'"):
        agent_class(other)(checkpoint=out / "final")
    broken = tmp_path / "broken"
    broken.mkdir()
    for item in (out / "final").iterdir():
        (broken / item.name).write_bytes(item.read_bytes())
    (broken / "weights.safetensors").write_bytes(b"\x80\x04not safetensors")  # a pickle's first bytes
    with pytest.raises(CheckpointError, match="not a valid safetensors file"):
        load_modules(broken, name, build_network)


# Branch choices on hand-set inputs.
@pytest.mark.parametrize("inputs, branch", [
    ((0, 0.0, 0.9, 0.9, 0.0), "move"),  # target out of sight: move, whatever the Q-maps say
    ((20, FREE_RING - 0.1, 0.0, 0.9, 0.9), "grasp"),  # seen and free: grasp it
    ((20, FREE_RING + 0.3, CONFIDENT_GRASP, 0.9, 0.9), "grasp"),  # hemmed in, a confident grasp
    ((20, FREE_RING + 0.3, 0.1, 0.6, 0.2), "push"),  # hemmed in, push more promising than move
    ((20, FREE_RING + 0.3, 0.1, 0.2, 0.6), "move"),  # hemmed in, move more promising than push
])
def test_mpgnet_heuristic_on_hand_set_inputs(inputs, branch):
    chosen, why = heuristic(*inputs)
    assert chosen == branch and why


def test_mpgnet_grasps_the_free_target_and_moves_a_neighbour_of_a_crowded_one():
    agent = MPGNetAgent(untrained=True)
    action, decision = agent.decide(_observation(target=True))
    assert decision["branch"] == "grasp" and "free" in decision["why"]
    assert _observation().instance[action[2], action[3]] == 2  # on the target
    action, decision = agent.decide(_observation(target=False))
    assert decision["branch"] == "move" and "out of sight" in decision["why"]
    assert _observation(target=False).instance[action[2], action[3]] == 1  # an object, never the table
    crowded = _observation(crowded=True)
    action, decision = agent.decide(crowded)
    assert decision["branch"] in ("move", "push") and "hemmed in" in decision["why"]
    if decision["branch"] == "move":
        assert crowded.instance[action[2], action[3]] == 3  # a neighbour, not the box far away
    assert set(decision) >= {"q_move", "q_push", "q_grasp", "why"}


def test_mpgnet_trains_its_grasp_branch_alone_first():
    from agents.pixelwise.base import Exploration

    agent = MPGNetAgent(untrained=True)
    early = Exploration(0.0, np.random.default_rng(0), GRASP_STAGE_STEPS - 1)
    _, decision = agent.decide(_observation(target=False), early)
    assert decision["branch"] == "grasp" and "stage 1" in decision["why"]
    _, decision = agent.decide(_observation(target=False), Exploration(0.0, np.random.default_rng(0), GRASP_STAGE_STEPS))
    assert decision["branch"] == "move"


def test_vpg_is_greedy_over_push_and_grasp():
    agent = TargetOrientedVPGAgent(untrained=True)
    observation = _observation()
    maps = agent.q_maps(observation)
    action, decision = agent.decide(observation)
    best = maps.reshape(2, -1).max(axis=1)
    assert action[0] == int(np.argmax(best)) and maps[tuple(action)] == best.max()
    assert decision[f"q_{decision['branch']}"] == pytest.approx(best.max())


# The command line.
def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    return exit_info.value.code, captured.out, captured.err


@pytest.mark.parametrize("name", SHIPPED_BASELINES)
def test_eval_plays_two_scenes_with_the_shipped_weights_and_records_the_decision_trace(name, tmp_path, capsys):
    from agents.runners.agent_setup import checkpoint_id
    from agents.runners.records import load_episodes, load_steps

    shipped = SHIPPED_CHECKPOINTS / name
    records = tmp_path / "eval"
    code, _, err = _cli(["eval", "--agent", name, "--objects", "5", "--scenes", "2", "--workers", "1",
                         "--image-size", "320x240", "--out", str(records), "--no-progress"], capsys)
    assert code == 0, err
    episodes, steps = load_episodes(records / "episodes.csv"), load_steps(records / "steps.csv")
    assert len(episodes) == 2 and set(episodes.checkpoint) == {checkpoint_id(shipped)}
    assert len(steps) == episodes.motions.sum() and (steps.why != "").all() and (steps.pixel != "").all()
    assert steps.angle.between(0, 360).all() and steps.q_push.notna().all()
    declared = AGENTS[name].decisions
    if name == "hierarchical":  # the high level has no Q for an action the planner has no candidate for
        assert steps.q_grasp[steps.action == "grasp"].notna().all() and steps.q_grasp.notna().any()
        assert steps.q_move[steps.action == "remove"].notna().all()
    else:
        assert steps.q_grasp.notna().all()
        assert steps.q_move.notna().all() == ("q_move" in declared)
    for column in set(DECISION_FIELDS) - set(declared):  # what the entry does not declare stays empty
        assert (steps[column].isna() | (steps[column].astype(str) == "")).all(), column
    assert set(steps.action) <= {"grasp", "push", "remove"}


def test_shipped_checkpoints_are_the_documented_training_runs():
    # docs/baselines.md "One interaction budget": VPG and HPL are the retraining's, at d2b15b4 under `realistic`,
    # each with its plateau verdict: HPL the budget (resumed once), VPG trained on to 11,500 motions because its
    # curve still rose at the budget; MPGNet is still the old 1,800-step run.
    provenance = {name: json.loads((SHIPPED_CHECKPOINTS / name / "provenance.json").read_text())
                  for name in SHIPPED_BASELINES}
    assert {name: p["steps"] for name, p in provenance.items()} == {
        "vpg": 11500, "hierarchical": INTERACTION_BUDGET, "mpgnet": 1800}
    assert {p["trainer"] for p in provenance.values()} == {"offpolicy"}
    assert [s["steps"] for s in provenance["vpg"]["sessions"]] == [INTERACTION_BUDGET, 11500]
    for name, resumed in (("vpg", INTERACTION_BUDGET), ("hierarchical", 1771)):
        run = provenance[name]
        assert run["resumed_from"] == resumed and run["commit"].startswith("d2b15b4")
        assert "--sensing realistic" in run["command"]
        assert "verdict" in json.loads((SHIPPED_CHECKPOINTS / name / "plateau.json").read_text())
    assert [s["steps"] for s in provenance["hierarchical"]["sessions"]] == [1771, INTERACTION_BUDGET]
    for name in SHIPPED_BASELINES:
        files = [p for p in (SHIPPED_CHECKPOINTS / name).iterdir() if p.suffix in (".json", ".safetensors")]
        assert sum(p.stat().st_size for p in files) <= 10 * 2**20
        assert agent_class(name)().checkpoint.config["agent"] == name  # loads, by default, without pickle


def test_untrained_and_trained_are_recorded_apart(tmp_path, capsys):
    code, _, err = _cli(["eval", "--agent", "vpg", "--untrained", "--objects", "3", "--scenes", "1", "--workers", "1",
                         "--image-size", "160x120", "--out", str(tmp_path), "--no-progress"], capsys)
    assert code == 0, err
    assert "untrained=True" in (tmp_path / "episodes.csv").read_text()
    code, _, err = _cli(["eval", "--agent", "xpgrl", "--untrained", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "--untrained is for the pixel-wise baselines" in err


# What a transition teaches.
def _motion(lifted: int | None = None) -> dict:
    return {"lifted": lifted, "removed": () if lifted is None else (lifted,), "displaced": ()}


def test_a_motion_that_changes_nothing_gets_no_future_term():
    # VPG's rule: without it a failed target grasp that moves nothing is worth 0.5 + 0.5 x itself = 1,
    # as much as one that lifts the target, and the greedy policy repeats it to the motion limit.
    agent = TargetOrientedVPGAgent(untrained=True)
    still = _observation()
    grasp = np.array([1, 3, 52, 52])  # on the target
    rows = agent.samples(still, grasp, still, -1.0, {"motion": _motion(), "target_id": 2}, False)["qmap"]
    assert [(r["rotation"], float(r["reward"]), float(r["done"])) for r in rows] == [(3, 0.5, 1.0), (11, 0.5, 1.0)]
    # Rows without a future term give 0 without a forward pass; live rows read the next map's best Q.
    batch = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    assert agent._next_max_q(agent.networks["qmap"], batch).tolist() == [0.0, 0.0]
    moved = _observation(target=False)  # the box still there, the target gone from view: the scene changed
    push = np.array([0, 0, 20, 20])
    rows = agent.samples(still, push, moved, -1.0, {"motion": _motion(), "target_id": 2}, False)["qmap"]
    assert len(rows) == 1 and float(rows[0]["done"]) == 0.0
    batch = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    maps = agent.q_maps(moved)  # on the float image; the replay holds colour in 1/255 steps
    assert agent._next_max_q(agent.networks["qmap"], batch).item() == pytest.approx(maps.max(), abs=1e-3)


def test_a_grasp_that_lifts_another_object_is_replayed_as_its_target_at_both_rotations():
    agent = TargetOrientedVPGAgent(untrained=True)
    before, after = _observation(), _observation()
    after.height[30:40, 30:40], after.instance[30:40, 30:40] = 0.0, 0  # the box was carried away
    after.image[3, 30:40, 30:40] = 0.0
    rows = agent.samples(before, np.array([1, 5, 35, 35]), after, -1.0, {"motion": _motion(1), "target_id": 2},
                         False)["qmap"]
    assert [(r["rotation"], float(r["reward"]), float(r["done"])) for r in rows] == [
        (5, 0.0, 0.0), (13, 0.0, 0.0), (5, 1.0, 1.0), (13, 1.0, 1.0)]
    assert rows[2]["image"][4, 35, 35] == 1 and rows[2]["image"][4, 52, 52] == 0  # the box is the target now


def test_exploration_draws_the_branch_and_acts_at_its_best_cell():
    from agents.pixelwise.base import Exploration

    agent = TargetOrientedVPGAgent(untrained=True)
    observation = _observation()
    maps = agent.q_maps(observation)
    rng = np.random.default_rng(0)
    branches = set()
    for _ in range(20):
        action, decision = agent.decide(observation, Exploration(1.0, rng, 0))
        branches.add(int(action[0]))
        assert decision["why"] == "exploring: random branch"
        assert maps[tuple(action)] == maps[action[0]].max()  # VPG explores over primitives, not over cells
    assert branches == {0, 1}


def test_learning_beside_the_motions_gives_the_same_run_twice(tmp_path):
    """The Q-learning step overlaps the next motion (as in VPG's code, in a child process); the weights and replay do not depend on timing."""
    runs = [train_offpolicy("vpg", 5, 3, tmp_path / f"run{k}", checkpoint_every=100, **TINY) for k in (0, 1)]
    first, second = (safetensors.torch.load_file(r.final / "weights.safetensors") for r in runs)
    assert first.keys() == second.keys() and all(first[k].equal(second[k]) for k in first)
    replays = [safetensors.numpy.load_file(r.out_dir / "checkpoints" / "step_000005" / REPLAY) for r in runs]
    assert all(np.array_equal(replays[0][k], replays[1][k]) for k in replays[0])
    fresh = TargetOrientedVPGAgent(untrained=True, seed=3)
    initial = fresh.networks["qmap"].state_dict()
    assert any(not initial[k.removeprefix("qmap.")].equal(v) for k, v in first.items() if k.startswith("qmap."))


def test_next_state_values_are_computed_once_per_distinct_next_state():
    """Rows sharing a next state (a grasp and its opposite rotation) get the value each would get alone."""
    from agents.pixelwise.base import compact

    agent = TargetOrientedVPGAgent(untrained=True, seed=0)
    states = [compact(_observation().image), compact(_observation(crowded=True).image)]
    rows = {"next_image": np.stack([states[0], states[1], states[0], states[1]]),
            "done": np.array([0.0, 0.0, 0.0, 1.0], np.float32)}
    together = agent._next_max_q(agent.networks["qmap"], rows).numpy()
    alone = [agent._next_max_q(agent.networks["qmap"], {"next_image": states[k][None], "done": np.zeros(1, np.float32)})
             .numpy()[0] for k in (0, 1)]
    assert np.allclose(together, [alone[0], alone[1], alone[0], 0.0], atol=1e-5) and together[0] == together[2]
