"""Issue 28's training signal: action heads whose support is [0, 1], a toy PPO that learns, the motions-left input."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.common.action_distribution import (
    BetaDistribution,
    BetaPolicy,
    SquashedGaussianDistribution,
    SquashedGaussianPolicy,
    policy_class,
)
from agents.common.checkpoint import PPOConfig, _SpacesEnv, build_model, load_checkpoint
from agents.common.networks import PaperCNN, network_config

BOUNDED = ("beta", "squashed")
EDGES = torch.tensor([[-1.0, 1.0], [1.0, -1.0], [-1.0 + 1e-9, 1.0 - 1e-9], [0.0, 0.0]])
"""Actions at and next to the ends of [-1, 1] (thresholds 0 and 1), and its middle."""


def _distribution(kind: str, n: int = 1):
    """One distribution per parameter extreme: very peaked at each end, very flat, and neutral."""
    if kind == "beta":
        raw = torch.tensor([[30.0, -30.0, -30.0, 30.0], [-30.0, 30.0, 30.0, -30.0], [-30.0, -30.0, -30.0, -30.0],
                            [0.0, 0.0, 0.0, 0.0]])
        return BetaDistribution(2).proba_distribution(raw.repeat(n, 1))
    mean = torch.tensor([[-8.0, 8.0], [8.0, -8.0], [0.0, 0.0], [0.0, 0.0]])
    return [SquashedGaussianDistribution(2).proba_distribution(mean.repeat(n, 1), torch.full((2,), log_std))
            for log_std in (-5.0, 2.0)]


def _each(kind: str, n: int = 1):
    made = _distribution(kind, n)
    return made if isinstance(made, list) else [made]


@pytest.mark.parametrize("kind", BOUNDED)
def test_samples_map_strictly_inside_the_unit_interval(kind):
    torch.manual_seed(0)
    for distribution in _each(kind, 500):
        for deterministic in (False, True):
            taus = (distribution.get_actions(deterministic=deterministic) + 1.0) / 2.0  # ThresholdEnv's mapping
            assert torch.isfinite(taus).all() and (taus > 0.0).all() and (taus < 1.0).all()


@pytest.mark.parametrize("kind", BOUNDED)
def test_log_prob_and_entropy_are_finite_at_the_ends(kind):
    torch.manual_seed(0)
    for distribution in _each(kind):
        for row in EDGES:
            assert torch.isfinite(distribution.log_prob(row.repeat(4, 1))).all()
        assert torch.isfinite(distribution.entropy()).all()


def test_beta_density_vanishes_at_the_ends_and_integrates_to_one():
    """No mass piled on an end: the Beta head's density (alpha, beta >= 1) falls to the ends, the Gaussian's clip does not."""
    distribution = BetaDistribution(1).proba_distribution(torch.zeros(1, 2))  # the initial head: alpha = beta = 1.69
    grid = torch.linspace(-1.0, 1.0, 20001)[1:-1].unsqueeze(1)
    density = distribution.log_prob(grid).exp()
    assert float(torch.trapezoid(density, grid.squeeze(1))) == pytest.approx(1.0, abs=1e-3)
    assert float(density[0]) < 0.01 and float(density[-1]) < 0.01 and float(density.max()) > 0.5


def test_the_policy_class_follows_the_network_config_and_old_configs_stay_gaussian():
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    obs = spaces.Box(-10.0, 10.0, (2, 36, 48), np.float32)
    assert policy_class("beta") is BetaPolicy and policy_class("squashed") is SquashedGaussianPolicy
    with pytest.raises(ValueError, match="unknown action distribution"):
        policy_class("uniform")
    legacy = {k: v for k, v in network_config().items() if k not in ("action_dist", "motions_left_input")}
    policy = build_model(_SpacesEnv(obs, box), PPOConfig(), {**legacy, "ortho_init": False}).policy
    assert type(policy).__name__ == "ActorCriticPolicy" and type(policy.action_dist).__name__ == "DiagGaussianDistribution"
    beta = build_model(_SpacesEnv(obs, box), PPOConfig(), network_config("beta")).policy
    assert isinstance(beta, BetaPolicy) and beta.action_net.out_features == 4 and not hasattr(beta, "log_std")
    assert float(beta.action_net.bias.detach().abs().max()) == 0.0  # SB3's orthogonal init: zero biases, gain 0.01


def test_shipped_checkpoints_load_with_the_head_and_input_they_were_trained_with():
    # The retrained `xpgrl` and `xpgrl-no-nbv` have the Beta head and `xpgrl-no-pg` its categorical one, all three with
    # the motions-left plane (a config that predates both keys builds the old clipped Gaussian: the test above).
    expected = {"xpgrl": ("beta", "BetaPolicy", True), "xpgrl-no-nbv": ("beta", "BetaPolicy", True),
                "xpgrl-no-pg": ("categorical", "ActorCriticPolicy", True)}
    for name, (action_dist, policy_class, motions_left) in expected.items():
        network = json.loads(Path(f"agents/checkpoints/{name}/config.json").read_text())["network"]
        assert network.get("action_dist", "gaussian") == action_dist
        policy = load_checkpoint(f"agents/checkpoints/{name}", name).model.policy
        assert type(policy).__name__ == policy_class
        assert policy.pi_features_extractor.motions_left_input is motions_left


class _Toy(gym.Env):
    """One-step episodes, a constant observation, reward `sign` times the sum of the thresholds: a bandit."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self, sign: float) -> None:
        self.sign = sign

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        tau = (np.clip(action, -1.0, 1.0) + 1.0) / 2.0
        return np.zeros(1, np.float32), float(self.sign * tau.sum()), True, False, {}


@pytest.mark.parametrize("kind", ["beta", "squashed", "gaussian"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_few_ppo_updates_move_the_mean_threshold_the_way_the_toy_rewards(kind, sign):
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO(policy_class(kind), _Toy(sign), n_steps=64, batch_size=32, n_epochs=4, learning_rate=3e-3,
                policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    obs = torch.zeros(1, 1)

    def mean_tau() -> np.ndarray:
        with torch.no_grad():
            return ((model.policy.get_distribution(obs).mode() + 1.0) / 2.0).numpy().reshape(-1)

    before = mean_tau()
    model.learn(384)  # 6 updates
    moved = (mean_tau() - before) * sign
    assert np.all(moved > 0.05), f"{kind}: the mean threshold moved by {moved * sign} (toy rewards sign {sign})"


# The motions left as an input (issue 28, item 2).
def test_paper_cnn_appends_the_motions_left_plane_as_one_feature():
    plain = PaperCNN(spaces.Box(0, 255, (2, 120, 160), np.uint8))
    with_input = PaperCNN(spaces.Box(0, 255, (3, 120, 160), np.uint8), motions_left_input=True)
    assert with_input.features_dim == plain.features_dim + 1
    obs = torch.rand(2, 3, 120, 160)
    obs[:, 2] = torch.tensor([4.0, -1.5]).view(2, 1, 1)
    assert with_input(obs)[:, -1].tolist() == [4.0, -1.5]
    with pytest.raises(ValueError, match="needs 3 channels"):
        PaperCNN(spaces.Box(0, 255, (2, 120, 160), np.uint8), motions_left_input=True)


def test_training_envs_get_the_input_their_network_config_names():
    from agents.runners.ppo_setup import RunConfig, _make_env

    for flag, channels in ((True, 3), (False, 2)):
        env = _make_env("xpgrl", (3,), 1_000_000, {"image_size": (160, 120)}, "analytic", None, worker=False,
                        motions_left_input=flag)
        assert env.observation_space.shape == (channels, 120, 160)
        env.close()
    assert RunConfig("xpgrl", 0, (3,), 1, 1).network["motions_left_input"] is False  # the paper's, unless train() says


def test_the_motions_left_input_is_what_the_env_reports(tmp_path):
    """A checkpoint trained with the input: its agent wraps the env with the plane, equal to info["motions_left"]."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.common.checkpoint import Normalization, save_checkpoint
    from agents.thresholds.xpgrl import XPGRLAgent
    from envs.mechanical_search_env import MechanicalSearchEnv

    observation = spaces.Box(0, 255, (3, 120, 160), np.uint8)
    vec = VecNormalize(DummyVecEnv([lambda: _SpacesEnv(observation, spaces.Box(-1.0, 1.0, (2,), np.float32))]))
    network = network_config("beta", motions_left_input=True)
    save_checkpoint(tmp_path / "ckpt", "xpgrl", build_model(vec, PPOConfig(), network, seed=0),
                    Normalization.from_vec_normalize(vec), PPOConfig(), {"command": "test"}, network,
                    observation_space=observation, perception={"scorer": "analytic"})
    agent = XPGRLAgent(tmp_path / "ckpt")
    assert isinstance(agent.model.policy, BetaPolicy)
    env = agent.wrap(MechanicalSearchEnv(num_objects=3, image_size=(320, 240)))
    obs, info = env.reset(options={"scene_index": 0})
    assert info["motions_left"] == 10 and obs.shape == (3, 120, 160) and (obs[2] == 10).all()
    for _ in range(2):
        action, _ = agent.predict(obs)
        assert np.all(np.abs(action) < 1.0)  # thresholds strictly inside (0, 1)
        obs, _, terminated, truncated, info = env.step(action)
        assert (obs[2] == info["motions_left"]).all() and info["motions_left"] == 10 - info["motions"]
        if terminated or truncated:
            break
    env.close()
