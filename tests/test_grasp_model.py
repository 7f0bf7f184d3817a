"""The learned grasp scorer: its inputs, its fit, its files, and that it ranks grasps as the physics would."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from perception.grasp_model import SHIPPED_MODEL, GraspModelError, GraspQualityNet, LearnedGraspScorer, ModelConfig, load_scorer
from perception.grasp_model_fit import FitSettings, fit_scorer, split_masks
from perception.grasp_patches import PATCH_CHANNELS, PATCH_SIZE, SCALARS, grasp_patches
from perception.grasps import GraspDetector
from tests.synthetic_scenes import frame, scene

BOX = ((0.0, 0.0, 0.06), (0.025, 0.04, 0.06))  # a 5 x 8 x 12 cm box standing on the table


def _box_view():
    view = frame(scene(BOX), eye=(0.0, -0.35, 0.45), center=(0.0, 0.0, 0.06))
    grasps = GraspDetector().detect(view)
    assert grasps, "the detector finds a grasp on a lone box"
    return view, grasps[0]


def _shifted(grasp, along_closing: float):
    pose = grasp.pose.copy()
    pose[:3, 3] += along_closing * pose[:3, 0]
    return dataclasses.replace(grasp, pose=pose)


def test_a_patch_shows_the_object_between_the_fingers():
    view, grasp = _box_view()
    images, scalars = grasp_patches(view, [grasp, _shifted(grasp, 0.05)])
    assert images.shape == (2, len(PATCH_CHANNELS), PATCH_SIZE, PATCH_SIZE) and scalars.shape == (2, len(SCALARS))
    centre = PATCH_SIZE // 2
    core = (slice(None), 2, slice(centre - 2, centre + 2), slice(centre - 2, centre + 2))
    assert images[core][0].mean() >= 0.75  # this object under the TCP (a few cells fall between sampled points)
    assert images[core][1].mean() == 0.0  # 5 cm aside: beside the box
    assert images[0, 3].sum() == 0  # no other object in view


def _synthetic_data(n_scenes: int = 60, per_scene: int = 12, seed: int = 0) -> dict[str, np.ndarray]:
    """Attempts whose outcome is whether the object fills the patch centre: a signal only the image carries."""
    rng = np.random.default_rng(seed)
    n = n_scenes * per_scene
    images = np.zeros((n, len(PATCH_CHANNELS), PATCH_SIZE, PATCH_SIZE), dtype=np.float16)
    lifted = rng.uniform(size=n) < 0.6
    for k in range(n):
        c = PATCH_SIZE // 2 + (0 if lifted[k] else int(rng.choice([-9, 9])))
        images[k, 2, 8:24, c - 4:c + 4] = 1.0
        images[k, 1] = 1.0
    return {"image": images, "scalars": rng.uniform(size=(n, len(SCALARS))).astype(np.float32), "lifted": lifted,
            "scene": np.repeat(np.arange(n_scenes), per_scene), "objects": np.full(n, 5),
            "is_target": np.zeros(n, dtype=bool), "analytic_score": np.full(n, 0.8, dtype=np.float32)}


def test_fitting_learns_what_only_the_patch_shows_and_is_calibrated():
    from reports.calibration import auroc, expected_calibration_error

    data = _synthetic_data(n_scenes=40, per_scene=6)
    scorer, log = fit_scorer(data, seed=0, settings=FitSettings(epochs=12, patience=12))
    held = split_masks(data["scene"], data["objects"])["held_out"]
    p = scorer.probabilities(data["image"][held].astype(np.float32), data["scalars"][held])
    assert ((p >= 0) & (p <= 1)).all()
    assert auroc(p, data["lifted"][held]) > 0.95
    assert expected_calibration_error(p, data["lifted"][held]) < 0.2
    assert log["train_attempts"] + log["calibration_attempts"] + log["held_out_attempts"] == len(data["lifted"])


def test_the_same_seed_fits_the_same_model():
    data = _synthetic_data(n_scenes=30, per_scene=4)
    a, _ = fit_scorer(data, seed=3, settings=FitSettings(epochs=2, patience=2))
    b, _ = fit_scorer(data, seed=3, settings=FitSettings(epochs=2, patience=2))
    x, s = data["image"][:8].astype(np.float32), data["scalars"][:8]
    assert np.array_equal(a.logits(x, s), b.logits(x, s))


def _saved(tmp_path: Path) -> tuple[LearnedGraspScorer, Path]:
    import torch

    torch.manual_seed(0)
    scorer = LearnedGraspScorer(GraspQualityNet(), ModelConfig(platt_slope=0.7, platt_offset=0.2))
    folder = tmp_path / "model"
    scorer.save(folder, {"command": "test"})
    return scorer, folder


def test_save_and_reload_give_identical_scores(tmp_path):
    scorer, folder = _saved(tmp_path)
    view, grasp = _box_view()
    again = load_scorer(folder)
    assert np.array_equal(scorer.score(view, [grasp]), again.score(view, [grasp]))
    assert again.config.platt_slope == 0.7


@pytest.mark.parametrize("damage", ["flip", "truncate", "config"])
def test_a_tampered_or_truncated_model_is_refused(tmp_path, damage):
    _, folder = _saved(tmp_path)
    weights = folder / "weights.safetensors"
    blob = bytearray(weights.read_bytes())
    if damage == "flip":
        blob[-5] ^= 0xFF
        weights.write_bytes(bytes(blob))
    elif damage == "truncate":
        weights.write_bytes(bytes(blob[: len(blob) // 2]))
    else:
        (folder / "config.json").write_text("{not json")
    with pytest.raises(GraspModelError, match="tampered|not a grasp-model config"):
        load_scorer(folder)


def test_a_missing_model_is_a_one_line_error(tmp_path):
    with pytest.raises(GraspModelError, match="holds no grasp model"):
        load_scorer(tmp_path)


def test_the_shipped_model_prefers_a_centred_grasp_to_one_with_a_finger_in_the_air():
    assert (SHIPPED_MODEL / "config.json").is_file(), "the learned scorer ships with the package"
    view, grasp = _box_view()
    scorer = load_scorer()
    # Same analytic features, so only the patch can tell them apart: 3.5 cm aside, one finger closes on air.
    good, bad = scorer.score(view, [grasp, _shifted(grasp, 0.035)])
    assert 0.0 <= bad < good <= 1.0


def test_the_detector_rescoring_keeps_candidates_and_records_the_analytic_score(tmp_path):
    _, folder = _saved(tmp_path)
    view, _ = _box_view()
    analytic = GraspDetector(scorer="analytic").detect(view)
    learned = GraspDetector(scorer=str(folder)).detect(view)
    assert len(learned) == len(analytic)
    assert sorted(g.details["analytic_score"] for g in learned) == sorted(g.score for g in analytic)
    assert [g.score for g in learned] == sorted((g.score for g in learned), reverse=True)


@pytest.mark.parametrize("argv, message", [
    (["eval", "--agent", "random", "--scorer", "learned"], "--scorer is for fixed-threshold"),
    (["eval", "--agent", "fixed-threshold", "--scorer", "no/such/model"], "--scorer must be analytic, learned or"),
    (["grasp-model", "fit", "--data", "no/such/data"], "no grasp-data shards"),
])
def test_scorer_options_refuse_bad_input_in_one_line(tmp_path, capsys, argv, message):
    from xpgrl_cli.app import main

    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
