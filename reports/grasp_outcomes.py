"""How well grasp scores predicted what the simulator did, measured on the grasps agents executed in episodes.

Reads `steps.csv`: every executed target grasp (`grasp`) and occluder removal (`remove`) with the
score it was chosen on (`q_target`, `q_occlude`) and its outcome (the object acted on was lifted).
Unlike isolated trials, these are the states episodes reach: later views, disturbed piles,
crowded targets.
"""

from __future__ import annotations

import pandas as pd

from reports.calibration import auroc, brier, expected_calibration_error

SCORE_OF_ACTION = {"grasp": "q_target", "remove": "q_occlude"}
"""The steps.csv column holding the score each executed primitive was chosen on."""


def executed_grasps(steps: pd.DataFrame) -> pd.DataFrame:
    """One row per executed grasp or removal: agent, options, objects, kind, score, lifted."""
    executed = steps[steps.action.isin(list(SCORE_OF_ACTION)) & steps.acted_on.notna()].copy()
    executed["kind"] = executed.action.map({"grasp": "target grasp", "remove": "removal"})
    executed["score"] = executed.q_target.where(executed.action == "grasp", executed.q_occlude).astype(float)
    executed["lifted_it"] = executed.lifted.notna() & (executed.lifted == executed.acted_on)
    keep = [c for c in ("agent", "options", "objects", "scene", "suite_seed", "step", "kind", "score", "lifted_it")
            if c in executed.columns]
    return executed[keep].dropna(subset=["score"]).reset_index(drop=True)


def score_figures(grasps: pd.DataFrame) -> pd.DataFrame:
    """Per kind (and both together): executed grasps, lift rate, AUROC, expected calibration error, Brier."""
    rows = []
    for kind, group in [("all", grasps), *grasps.groupby("kind")]:
        scores, labels = group.score.to_numpy(float), group.lifted_it.to_numpy(bool)
        rows.append({"kind": kind, "grasps": len(group), "lift_rate": labels.mean() if len(group) else float("nan"),
                     "auroc": auroc(scores, labels), "ece": expected_calibration_error(scores, labels),
                     "brier": brier(scores, labels)})
    return pd.DataFrame(rows)
