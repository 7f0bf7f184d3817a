"""Calibration metrics have known answers; the calibrate command runs real simulated grasps."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from reports.calibration import auroc, brier, fit_logistic, reliability


def test_auroc_known_answers():
    labels = np.array([0, 0, 1, 1], dtype=bool)
    assert auroc(np.array([0.1, 0.2, 0.8, 0.9]), labels) == 1.0
    assert auroc(np.array([0.9, 0.8, 0.2, 0.1]), labels) == 0.0
    assert auroc(np.full(4, 0.5), labels) == 0.5
    assert auroc(np.array([0.1, 0.6, 0.4, 0.9]), labels) == 0.75
    assert np.isnan(auroc(np.array([0.3, 0.4]), np.array([True, True])))


def test_brier_and_reliability():
    scores = np.array([0.05, 0.15, 0.95, 0.92])
    labels = np.array([0, 0, 1, 0], dtype=bool)
    # (0.05^2 + 0.15^2 + 0.05^2 + 0.92^2) / 4, worked out by hand.
    assert brier(scores, labels) == pytest.approx(0.218475)
    assert brier(np.array([1.0, 0.0]), np.array([True, False])) == 0.0
    table = reliability(scores, labels, bins=10)
    assert table.n.sum() == 4 and len(table) == 10
    assert table.loc[9, "n"] == 2 and table.loc[9, "success_rate"] == 0.5


def test_logistic_fit_recovers_the_direction():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(400, 2))
    y = rng.uniform(size=400) < 1 / (1 + np.exp(-(6 * x[:, 0] - 3)))
    weights, bias = fit_logistic(x, y)
    assert weights[0] > 3 and abs(weights[1]) < 1.5 and bias < -1


@pytest.mark.slow
def test_calibrate_command(tmp_path, capsys):
    from xpgrl_cli.app import main

    out = tmp_path / "cal"
    with pytest.raises(SystemExit) as exit_info:
        main(["calibrate", "--attempts", "20", "--objects", "4", "--per-scene", "3", "--out", str(out)])
    assert exit_info.value.code == 0, capsys.readouterr().err
    result = json.loads((out / "calibration.json").read_text())
    trials = pd.read_csv(out / "trials.csv")
    assert result["attempts"] == len(trials) == 20
    assert result["success_rate"] == pytest.approx(trials.lifted.mean(), abs=1e-4)
    assert result["auroc"] == pytest.approx(auroc(trials.score.to_numpy(), trials.lifted.to_numpy()), abs=1e-4, nan_ok=True)
    assert (out / "reliability.png").stat().st_size > 1000
