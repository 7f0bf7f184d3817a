"""What the thresholds depend on (`agents.thresholds.diagnostics`): rank correlations and the share of decisions
the tuned constants would have made otherwise, on frames whose answer is known by construction."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from agents.thresholds.diagnostics import CONTEXT, STATISTICS, decision_statistics, differs, with_constants
from agents.thresholds.references import TUNED_THRESHOLDS


def _decisions(n: int = 200, seed: int = 0) -> pd.DataFrame:
    """tau1 falls with the motions left (plus noise), tau2 rises with the target's pixels; scores unrelated."""
    rng = np.random.default_rng(seed)
    left = rng.integers(1, 11, n)
    pixels = rng.integers(0, 5000, n)
    return pd.DataFrame({"tau1": np.clip(0.9 - 0.08 * left + rng.normal(0, 0.02, n), 0, 1),
                         "tau2": np.clip(pixels / 5000 + rng.normal(0, 0.02, n), 0, 1),
                         "q_target": rng.uniform(0, 1, n), "q_occlude": rng.uniform(0, 1, n),
                         "target_visible_px": pixels, "motions_left": left, "scorer": "analytic"})


def test_rank_correlations_have_the_sign_and_size_built_in():
    stats = decision_statistics(_decisions())
    assert list(stats) == list(STATISTICS) and stats["decisions"] == 200
    assert stats["rho_tau1_motions_left"] < -0.95 and stats["rho_tau2_target_visible_px"] > 0.95
    for unrelated in ("rho_tau1_target_visible_px", "rho_tau1_q_target", "rho_tau2_motions_left", "rho_tau2_q_occlude"):
        assert abs(stats[unrelated]) < 0.2, unrelated
    assert stats["rho_max_abs"] == pytest.approx(max(abs(stats["rho_tau1_motions_left"]),
                                                     abs(stats["rho_tau2_target_visible_px"])))
    assert stats["tau1_q10"] <= stats["tau1_q25"] <= stats["tau1_q50"] <= stats["tau1_q75"] <= stats["tau1_q90"]
    assert stats["tau1_q50"] == pytest.approx(_decisions().tau1.median())
    # The same frame played with the constants: Algorithm 1 picks what they pick, nothing differs.
    tau1, tau2 = TUNED_THRESHOLDS["analytic"]
    constant = decision_statistics(_decisions().assign(tau1=tau1, tau2=tau2))
    assert constant["differ_share"] == 0 and all(math.isnan(constant[f"rho_tau1_{c}"]) for c in CONTEXT)


def test_share_differing_from_the_constants_by_hand():
    # analytic constants 0.3 / 0.5; learned 0.15 / 0.2.
    frame = pd.DataFrame([
        {"tau1": 0.4, "tau2": 0.6, "q_target": 0.35, "q_occlude": 0.8, "scorer": "analytic"},  # constants grasp; rule removes
        {"tau1": 0.4, "tau2": 0.6, "q_target": 0.9, "q_occlude": 0.8, "scorer": "analytic"},  # both grasp
        {"tau1": 0.4, "tau2": 0.6, "q_target": 0.0, "q_occlude": 0.55, "scorer": "analytic"},  # constants remove; rule looks
        {"tau1": 0.0, "tau2": 0.0, "q_target": 0.0, "q_occlude": 0.0, "scorer": "analytic"},  # no candidates: both look
        {"tau1": 0.3, "tau2": 0.5, "q_target": 0.0, "q_occlude": 0.25, "scorer": "learned"},  # learned constants remove
        {"tau1": 0.6, "tau2": 0.7, "q_target": 0.0, "q_occlude": 0.55, "scorer": "analytic",  # No-NBV fell back to
         "branch": "remove_occluder"},  # what the constants pick: not counted
    ])
    frame["target_visible_px"], frame["motions_left"] = 0, 10
    frame["branch"] = frame.branch.fillna("")
    assert list(differs(with_constants(frame))) == [True, False, True, False, True, False]
    assert decision_statistics(frame)["differ_share"] == pytest.approx(3 / 6)
    # Without a scorer column the argument decides: with the learned constants the first row grasps too.
    assert list(with_constants(frame.drop(columns="scorer"), "learned").fixed_tau1) == [0.15] * 6


def test_no_threshold_decision_gives_nan_statistics():
    stats = decision_statistics(pd.DataFrame({"tau1": [None], "tau2": [None], "q_target": [0.5], "q_occlude": [0.2]}))
    assert stats["decisions"] == 0 and all(math.isnan(v) for k, v in stats.items() if k != "decisions")
    few = decision_statistics(_decisions(2))  # two decisions: no correlation
    assert few["decisions"] == 2 and math.isnan(few["rho_tau1_motions_left"]) and not math.isnan(few["differ_share"])


class _FakeModel:
    """What TrainingCallback reads of a PPO model: the step count and SB3's logger."""

    def __init__(self) -> None:
        from stable_baselines3.common.logger import Logger

        self.num_timesteps = 0
        self.logger = Logger(folder=None, output_formats=[])

    def get_env(self) -> None:
        return None


def test_the_callback_writes_a_row_per_checkpoint_from_the_rollouts_and_updates(tmp_path):
    from agents.runners.ppo_callback import DIAGNOSTICS_COLUMNS, TrainingCallback

    model, saved = _FakeModel(), []
    path = tmp_path / "diagnostics.csv"
    callback = TrainingCallback(lambda: saved.append(model.num_timesteps) or tmp_path, every=4, total=8, progress=False,
                                diagnostics=path, scorer="analytic")
    callback.init_callback(model)
    callback.on_training_start({}, {})
    for update in range(2):  # two rollouts of 4 steps, an update after each
        callback.on_rollout_start()
        for k in range(4):
            model.num_timesteps += 1
            left = 9 - k  # after the motion; the decision had one more
            decision = {"tau1": 0.1 * (k + 1), "tau2": 0.5, "q_target": 0.25, "q_occlude": 0.0, "target_visible_px": 10 * k,
                        "branch": "", "scorer": "analytic"}
            callback.update_locals({"dones": [k == 3], "infos": [{"decision": decision, "motions_left": left}]})
            callback.on_step()
        callback.on_rollout_end()
        for key, value in (("entropy_loss", -1.0 - update), ("approx_kl", 0.01 * (update + 1)),
                           ("explained_variance", 0.5), ("n_updates", 4 * (update + 1))):
            model.logger.record(f"train/{key}", value)
    callback.on_training_end()
    callback.checkpoint()  # the trainer's last checkpoint
    rows = pd.read_csv(path)
    assert saved == [4, 8] and list(rows.columns) == list(DIAGNOSTICS_COLUMNS) and rows.steps.tolist() == [4, 8]
    assert rows.decisions.tolist() == [4, 4] and rows.updates.tolist() == [1, 1]
    assert rows.entropy.tolist() == [1.0, 2.0] and rows.approx_kl.tolist() == pytest.approx([0.01, 0.02])
    # tau1 rises as the motions left fall; with tau1 0.1 and 0.2 the target (0.25) is grasped, the constant 0.3 does not.
    assert rows.rho_tau1_motions_left.tolist() == pytest.approx([-1.0, -1.0])
    assert rows.differ_share.tolist() == [0.5, 0.5] and rows.tau1_q50.tolist() == pytest.approx([0.25, 0.25])
    # A resumed session drops rows past the checkpoint it starts from.
    model.num_timesteps = 4
    resumed = TrainingCallback(lambda: tmp_path, 4, 8, False, diagnostics=path)
    resumed.init_callback(model)
    resumed.on_training_start({}, {})
    assert pd.read_csv(path).steps.tolist() == [4]
