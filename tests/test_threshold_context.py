"""The context of each decision (target visibility, failed grasps so far) in steps.csv, and its pictures."""

from __future__ import annotations

import pandas as pd

from agents.runners.evaluation import run_episode
from reports.records import STEP_COLUMNS, append_rows, load_steps


class _ScriptedEnv:
    """Replays hand-written motions (no simulation): each step's motion and decision come from the script."""

    def __init__(self, script: list[tuple[dict, dict | None]]) -> None:
        self.script = list(script)

    def reset(self, options: dict) -> tuple[None, dict]:
        return None, {"suite_seed": 1, "target_name": "banana", "target_visible_fraction": 0.4}

    def step(self, action) -> tuple[None, float, bool, bool, dict]:
        motion, decision = self.script.pop(0)
        done = not self.script
        info = {"motion": motion, "success": done and motion["lifted"] == 7, "reason": "success" if done else ""}
        if decision is not None:
            info["decision"] = decision
        return None, -1.0, done, False, info


class _Constant:
    name = "fixed-threshold"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return None, state


def _motion(primitive: str, lifted: int | None = None, feasible: bool = True) -> dict:
    return {"primitive": primitive, "feasible": feasible, "succeeded": lifted is not None, "lifted": lifted,
            "reason": "lifted" if lifted is not None else ("nothing_lifted" if feasible else "no_target_grasp"),
            "removed": (), "displaced": ()}


def test_steps_record_visibility_and_the_failed_grasps_before_each_decision():
    decided = {"branch": "grasp_target", "q_target": 0.9, "q_occlude": 0.8, "tau1": 0.3, "tau2": 0.5}
    script = [(_motion("grasp"), decided | {"target_visible_px": 120}),  # failed target grasp
              (_motion("move_camera", lifted=None), decided | {"target_visible_px": 0}),  # a camera move is no grasp
              (_motion("remove", lifted=3), decided | {"target_visible_px": 40}),  # lifted an occluder
              (_motion("remove", feasible=False), decided | {"target_visible_px": 40}),  # infeasible: nothing executed
              (_motion("remove"), None),  # failed removal, by an agent without a decision dict
              (_motion("grasp", lifted=7), decided | {"target_visible_px": 900})]
    _, steps = run_episode(_Constant(), _ScriptedEnv(script), 5, 0, 1)
    assert [s["failed_grasps"] for s in steps] == [0, 1, 1, 1, 1, 2]
    assert [s["target_visible_px"] for s in steps] == [120, 0, 40, 40, None, 900]
    assert all(list(s) == list(STEP_COLUMNS) for s in steps)


def test_steps_csv_without_the_context_columns_loads_them_empty_and_grows(tmp_path):
    older = [c for c in STEP_COLUMNS if c not in ("target_visible_px", "failed_grasps")]
    row = {"agent": "xpgrl", "objects": 5, "scene": 0, "suite_seed": 1, "step": 1, "action": "grasp", "q_target": 0.8,
           "q_occlude": 0.0, "tau1": 0.4, "tau2": 0.6, "branch": "grasp_target", "acted_on": 2,
           "action_succeeded": True, "reward": 1000.0, "reason": "target_lifted", "lifted": 2}
    path = tmp_path / "steps.csv"
    path.write_text(",".join(older) + "\n" + ",".join(str(row.get(c, "")) for c in older) + "\n")
    loaded = load_steps(path)
    assert loaded.target_visible_px.isna().all() and loaded.failed_grasps.isna().all()
    append_rows(path, [row | {"scene": 1, "target_visible_px": 310, "failed_grasps": 2}], STEP_COLUMNS)
    grown = load_steps(path)
    assert path.read_text().splitlines()[0] == ",".join(STEP_COLUMNS)
    assert grown.target_visible_px.tolist()[1] == 310 and grown.failed_grasps.tolist()[1] == 2
    assert pd.isna(grown.failed_grasps.iloc[0])
