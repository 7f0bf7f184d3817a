"""The context of each decision (target visibility, failed grasps so far) in steps.csv, and its pictures."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from agents.runners.episode import run_episode
from agents.runners.records import EPISODE_COLUMNS, STEP_COLUMNS, append_rows, load_steps
from reports import threshold_context as tc
from reports.plots import save
from xpgrl_cli.app import main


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
    decided = {"branch": "grasp_target", "q_target": 0.9, "q_occlude": 0.8, "tau1": 0.3, "tau2": 0.5, "scorer": "learned"}
    script = [(_motion("grasp"), decided | {"target_visible_px": 120}),  # failed target grasp
              (_motion("move_camera", lifted=None), decided | {"target_visible_px": 0}),  # a camera move is no grasp
              (_motion("remove", lifted=3), decided | {"target_visible_px": 40}),  # lifted an occluder
              (_motion("remove", feasible=False), decided | {"target_visible_px": 40}),  # infeasible: nothing executed
              (_motion("remove"), None),  # failed removal, by an agent without a decision dict
              (_motion("grasp", lifted=7), decided | {"target_visible_px": 900})]
    _, steps = run_episode(_Constant(), _ScriptedEnv(script), 5, 0, 1)
    assert [s["failed_grasps"] for s in steps] == [0, 1, 1, 1, 1, 2]
    assert [s["target_visible_px"] for s in steps] == [120, 0, 40, 40, None, 900]
    assert [s["scorer"] for s in steps] == ["learned"] * 4 + [""] + ["learned"]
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


def _decision(agent: str, scene: int, step: int, q_target: float, q_occlude: float, tau1: float | None,
              tau2: float | None, pixels: int | None, failed: int | None, objects: int = 5) -> dict:
    return {"agent": agent, "objects": objects, "scene": scene, "suite_seed": 1, "step": step, "action": "grasp",
            "q_target": q_target, "q_occlude": q_occlude, "tau1": tau1, "tau2": tau2, "branch": "grasp_target",
            "acted_on": 1, "action_succeeded": False, "reward": -1.0, "reason": "nothing_lifted", "lifted": None,
            "removed": "", "displaced": "", "target_visible_px": pixels, "failed_grasps": failed}


def _synthetic() -> pd.DataFrame:
    """xpgrl decisions worked by hand against the constants (0.3, 0.5), a fixed-threshold one, and a vpg one."""
    return pd.DataFrame([
        _decision("xpgrl", 0, 1, 0.35, 0.8, 0.4, 0.6, 0, 0) | {"branch": "remove_occluder"},  # constants grasp (0.35 > 0.3)
        _decision("xpgrl", 0, 2, 0.9, 0.8, 0.4, 0.6, 999, 1),  # both grasp
        _decision("xpgrl", 1, 1, 0.0, 0.55, 0.4, 0.6, 1000, 2, objects=10) | {"branch": "next_best_view"},  # constants remove
        _decision("xpgrl", 1, 2, 0.0, 0.0, 0.4, 0.6, 7000, 5, objects=10) | {"branch": "next_best_view"},  # both look
        _decision("fixed-threshold", 0, 1, 0.35, 0.8, 0.3, 0.5, 20, 0),
        # No-NBV: its rule looks (0.0 < 0.6, 0.55 < 0.7), its fallback removes, as the constants would.
        _decision("xpgrl-no-nbv", 0, 1, 0.0, 0.55, 0.6, 0.7, 20, 0) | {"branch": "remove_occluder"},
        # Its rule looks again, its fallback grasps the target (0.2 > 0: a candidate), the constants would remove.
        _decision("xpgrl-no-nbv", 0, 2, 0.2, 0.6, 0.6, 0.7, 20, 0) | {"branch": "grasp_target"},
        _decision("vpg", 0, 1, None, None, None, None, None, 0),  # no thresholds: left out
    ])


def test_decision_context_bins_and_branch_changes_by_hand():
    context = tc.decision_context(_synthetic())
    assert tc.fixed_thresholds("analytic") == (0.3, 0.5) and tc.fixed_thresholds("learned") == (0.15, 0.2)
    assert set(context.scorer) == {"analytic"} and set(context.fixed_tau2) == {0.5}  # no scorer recorded: analytic
    assert list(context.agent) == ["xpgrl"] * 4 + ["fixed-threshold"] + ["xpgrl-no-nbv"] * 2
    assert list(context.columns) == list(tc.CONTEXT_COLUMNS)
    assert list(context.visibility.astype(str)) == ["unseen", "1-999", "1k-3k", ">=6k", "1-999", "1-999", "1-999"]
    assert list(context.failures.astype(str)) == ["0", "1", "2", "3+", "0", "0", "0"]
    assert list(context.motions_left) == [10, 9, 10, 9, 10, 10, 9]  # the motion limit minus the motions before
    assert list(context.fixed_branch) == ["grasp_target", "grasp_target", "remove_occluder", "next_best_view",
                                          "grasp_target", "remove_occluder", "remove_occluder"]
    assert list(context.rule_branch)[5:] == ["next_best_view", "next_best_view"]
    assert list(context.changed) == [True, False, True, False, False, False, True]
    changes = tc.changes(context).set_index("method")
    assert changes.loc["xpgrl", "changed"] == 2 and changes.loc["xpgrl", "changed_share"] == 0.5
    assert changes.loc["xpgrl", "which"] == "grasp_target -> remove_occluder: 1; remove_occluder -> next_best_view: 1"
    assert changes.loc["fixed-threshold", "changed"] == 0
    assert changes.loc["xpgrl-no-nbv", "which"] == "remove_occluder -> grasp_target: 1"  # its fallback, not its rule
    table = tc.context_table(context)
    cell = table[(table.method == "xpgrl") & (table.dimension == "objects") & (table["bin"] == "10")].iloc[0]
    assert cell.decisions == 2 and cell.changed_share == 0.5
    # The constants are the scorer's: with the learned scorer's 0.15 / 0.2 an occluder at 0.4 is removed.
    learned = [_decision("xpgrl", 2, 1, 0.0, 0.4, 0.4, 0.5, 10, 0) | {"branch": "next_best_view", "scorer": scorer}
               for scorer in ("learned", "")]
    by_scorer = tc.decision_context(pd.DataFrame(learned).assign(options=["", "scorer=learned"]))
    assert list(by_scorer.fixed_branch) == ["remove_occluder"] * 2 and by_scorer.changed.all()
    assert list(by_scorer.scorer) == ["learned", "learned"]  # the column, else the option
    records = tc.context_records(context)
    assert records[0]["visibility"] == "unseen" and records[1]["target_visible_px"] == 999
    assert isinstance(records[1]["failed_grasps"], int) and json.loads(json.dumps(records)) == records
    assert list(context.after_failure) == ["", "moved nothing", "", "moved nothing", "", "", ""]
    assert context.tau1_step.tolist()[1] == 0 and pd.isna(context.tau1_step.iloc[0])
    # tau2 rises with the failures and falls with the target's pixels; tau1 is constant: no correlation.
    rising = pd.DataFrame([_decision("xpgrl", 0, k, 0.9, 0.8, 0.4, 0.5 + 0.1 * k, 1000 - 100 * k, k) for k in range(4)])
    row = tc.dependence(tc.decision_context(rising)).set_index("threshold")
    assert row.loc["tau2", "rho_failed_grasps"] == pytest.approx(1.0)
    assert row.loc["tau2", "rho_target_visible_px"] == pytest.approx(-1.0) and pd.isna(row.loc["tau2", "rho_objects"])
    moved = tc.after_failures(tc.decision_context(rising.assign(displaced=["", "", "4", ""]))).set_index("after")
    assert moved.loc["moved objects", "decisions"] == 1 and moved.loc["moved objects", "tau2_max"] == pytest.approx(0.1)
    assert moved.loc["moved nothing", "decisions"] == 2
    assert pd.isna(row.loc["tau1", "rho_failed_grasps"]) and row.loc["tau1", "iqr"] == 0
    assert row.loc["tau2", "rho_motions_left"] == pytest.approx(-1.0)  # steps 0..3: tau2 rises as motions run out


def test_thresholds_against_motions_left_table_and_panel():
    # tau1 rises by 0.2 a step over two episodes of 3 and 2 steps: per motions left, its median and the decisions.
    steps = pd.DataFrame([_decision("xpgrl", scene, k, 0.35, 0.8, 0.2 * k, 0.6, 100, 0) | {"branch": ""}
                          for scene, n in ((0, 3), (1, 2)) for k in range(1, n + 1)])
    context = tc.decision_context(steps)
    assert list(context.motions_left) == [10, 9, 8, 10, 9]
    table = tc.by_motions_left(context)
    assert list(table.motions_left) == [10, 9, 8] and list(table.decisions) == [2, 2, 1]
    assert table.tau1_median.tolist() == pytest.approx([0.2, 0.4, 0.6])
    # The constants' tau1 0.3 grasps the 0.35 target, as tau1 0.2 does; 0.4 and 0.6 remove the occluder instead.
    assert table.changed_share.tolist() == [0.0, 1.0, 1.0]
    assert tc.dependence(context).set_index("threshold").loc["tau1", "rho_motions_left"] == pytest.approx(-1.0)
    figure = tc.context_figure(context)
    panel = figure.axes[list(tc.DIMENSIONS).index("motions_left")]  # tau1's row: one box per motions-left value
    assert [t.get_text() for t in panel.get_xticklabels()] == ["8", "9", "10"]
    assert panel.get_xlabel() == "" and figure.axes[len(tc.DIMENSIONS) + 3].get_xlabel() == "motions left at the decision"


@pytest.mark.parametrize("case", ["full", "older records", "no threshold agent"])
def test_every_figure_is_drawn_from_a_tiny_frame(tmp_path, case):
    steps = _synthetic()
    if case == "older records":
        steps = steps.drop(columns=["target_visible_px", "failed_grasps"])
    elif case == "no threshold agent":
        steps = steps[steps.agent == "vpg"]
    context = tc.decision_context(steps)
    assert context.empty == (case == "no threshold agent")
    if case == "older records":
        assert context.visibility.isna().all() and context.failed_grasps.isna().all()
        assert set(tc.context_table(context).dimension) == {"objects", "motions_left"}  # the step is always recorded
    for name, draw in (("context", tc.context_figure), ("scores", tc.score_figure), ("changes", tc.change_figure)):
        png, pdf = save(draw(context), tmp_path / name)
        assert png.stat().st_size > 1000 and pdf.is_file()
    save(tc.episode_figure(tc.decision_context(_synthetic()).iloc[:2]), tmp_path / "episode")
    assert (tmp_path / "episode.png").is_file()


def _records(folder, with_context: bool = True):
    episodes = [{"agent": agent, "objects": 5, "scene": 0, "suite_seed": 1, "success": True, "motions": 2,
                 "reason": "success", "target": "banana", "target_visible_fraction": 0.5, "grasps": 2, "removals": 0,
                 "pushes": 0, "camera_moves": 0, "infeasible": 0, "wall_time_s": 1.0, "checkpoint": "", "options": ""}
                for agent in ("xpgrl", "fixed-threshold")]
    append_rows(folder / "episodes.csv", episodes, EPISODE_COLUMNS)
    steps = [_decision(agent, 0, k, 0.35, 0.8, tau, tau + 0.2, 500 * k, k - 1) | {"branch": branch}
             for agent, tau, branch in (("xpgrl", 0.4, "remove_occluder"), ("fixed-threshold", 0.3, "grasp_target"))
             for k in (1, 2)]
    columns = STEP_COLUMNS if with_context else [c for c in STEP_COLUMNS if c not in ("target_visible_px", "failed_grasps")]
    append_rows(folder / "steps.csv", steps, columns)


@pytest.mark.parametrize("with_context", [True, False])
def test_the_report_lists_the_threshold_context_figures(tmp_path, capsys, with_context):
    records, out = tmp_path / "records", tmp_path / "report"
    records.mkdir()
    _records(records, with_context)
    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--results", str(records), "--out", str(out)])
    assert exit_info.value.code == 0, capsys.readouterr().err
    report = (out / "report.md").read_text()
    for name in ("threshold_context", "threshold_scores", "threshold_changes"):
        assert f"![{name}](figures/{name}.png)" in report and (out / "figures" / f"{name}.png").is_file()
    assert "| XPG-RL | 2 | 2 | 100.0 | grasp_target -> remove_occluder: 2 |" in report
    assert ("predate the context columns" in report) != with_context
    assert "The thresholds per motions left" in report and "| XPG-RL | 10 | 1 |" in report  # method, motions left, decisions
    rows = pd.read_csv(out / "tables" / "decision_context.csv")
    assert len(rows) == 4 and list(rows.columns) == list(tc.CONTEXT_COLUMNS)
