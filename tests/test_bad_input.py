"""Bad input refused at start-up (issue 26): huge integers, empty lists and paths, foreign folders; quiet orphans."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer

from xpgrl_cli.app import main

HUGE = "99999999999999999999999"
FAST_EVAL = ["--objects", "3", "--scenes", "1", "--workers", "1", "--image-size", "160x120", "--no-progress"]


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    return exit_info.value.code, captured.out, captured.err


def one_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def folder_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# Fault 1: an integer the records cannot hold is refused before anything runs.
@pytest.mark.parametrize("argv", [
    ["eval", "--agent", "random", *FAST_EVAL, "--suite-seed", HUGE],
    ["eval", "--agent", "random", *FAST_EVAL, "--scenes", HUGE],
    ["demo", "--agent", "random", "--objects", "3", "--suite-seed", HUGE],
    ["demo", "--agent", "random", "--objects", "3", "--scene", HUGE],
    ["scene", "--objects", "3", "--suite-seed", HUGE],
    ["scene", "--objects", "3", "--scene", HUGE],
    ["train", "--agent", "xpgrl", "--seed", HUGE],
    ["train", "--agent", "xpgrl", "--steps", HUGE],
    ["calibrate", "--suite-seed", HUGE],
    ["reproduce", "--scenes", HUGE],
    ["grasp-model", "collect", "--scenes", HUGE],
    ["grasp-model", "fit", "--seed", HUGE],
    ["bench", "--steps", HUGE],
    ["eval", "--agent", "random", *FAST_EVAL, "--suite-seed", str(2**31)],
], ids=lambda argv: f"{argv[0]} {argv[-2]} {argv[-1][:6]}")
def test_a_huge_integer_is_refused_and_the_folder_is_untouched(tmp_path, capsys, argv):
    out = tmp_path / "out"
    code, _, err = run([*argv, "--out", str(out)], capsys)
    assert code == 2
    assert "Invalid value" in one_line(err)
    assert not out.exists()


def test_a_huge_seed_leaves_an_existing_records_folder_as_it_was(tmp_path, capsys):
    out = tmp_path / "records"
    code, _, err = run(["eval", "--agent", "random", *FAST_EVAL, "--out", str(out)], capsys)
    assert code == 0, err
    before = folder_bytes(out)
    code, _, err = run(["eval", "--agent", "random", *FAST_EVAL, "--suite-seed", HUGE, "--out", str(out)], capsys)
    assert code == 2 and "--suite-seed" in one_line(err)
    assert folder_bytes(out) == before


def test_the_largest_seed_is_one_every_seeded_part_takes():
    from stable_baselines3.common.utils import set_random_seed

    from envs.presets import PRESET_SUITE_SEEDS
    from perception.suites import CALIBRATION_SUITE_SEED, TRAIN_SUITE_SEED
    from xpgrl_cli.options import MAX_SEED

    assert max(*PRESET_SUITE_SEEDS.values(), TRAIN_SUITE_SEED, CALIBRATION_SUITE_SEED) < MAX_SEED < 2**63
    set_random_seed(MAX_SEED)  # numpy's legacy seeding refuses 2**32 and above


# Fault 7: empty object counts, an empty --out, a folder named episodes.csv, report folders' mode.
@pytest.mark.parametrize("text", ["5,,10", "5,", ",5", " , "])
def test_an_empty_object_count_is_refused(text):
    from xpgrl_cli.bench_cmd import parse_counts

    with pytest.raises(typer.BadParameter, match="an empty count"):
        parse_counts(text)


def test_an_empty_object_count_is_one_line_at_the_cli(tmp_path, capsys):
    code, _, err = run(["eval", "--agent", "random", "--objects", "5,,10", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "an empty count" in one_line(err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv", [["scene", "--objects", "3"], ["eval", "--agent", "random", *FAST_EVAL],
                                  ["demo", "--agent", "random", "--objects", "3"], ["report", "--results", "."],
                                  ["calibrate"], ["train", "--agent", "xpgrl"], ["bench", "--rows", "step"]])
def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code, _, err = run([*argv, "--out", ""], capsys)
    assert code == 2 and "--out" in one_line(err) and "empty" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["episodes.csv", "steps.csv"])
def test_a_folder_named_like_a_records_file_is_bad_input(tmp_path, capsys, name):
    records = tmp_path / "records"
    (records / name).mkdir(parents=True)
    code, _, err = run(["eval", "--agent", "random", *FAST_EVAL, "--out", str(records)], capsys)
    assert code == 2 and "is a folder" in one_line(err) and name in err
    assert [p.name for p in records.iterdir()] == [name]


def test_a_folder_named_episodes_csv_is_bad_input_for_report(tmp_path, capsys):
    (tmp_path / "records" / "episodes.csv").mkdir(parents=True)
    code, _, err = run(["report", "--results", str(tmp_path / "records"), "--out", str(tmp_path / "report")], capsys)
    assert code == 2 and "episodes.csv" in one_line(err)
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize("umask", [0o022, 0o007])
def test_a_report_folder_follows_the_umask(tmp_path, monkeypatch, umask):
    from test_report import hand_made

    from reports import report
    from reports.loading import load_results
    from reports.report import write_report

    (tmp_path / "records").mkdir()
    records = hand_made(tmp_path / "records")
    # Only the folder's mode is at stake: a one-file report keeps the test fast.
    monkeypatch.setattr(report, "_write", lambda results, scratch, notes, command=None:
                        (scratch / report.REPORT_FILE).write_text("#"))
    saved = os.umask(umask)
    try:
        write_report(load_results([records]), tmp_path / "report")
    finally:
        os.umask(saved)
    assert stat.S_IMODE((tmp_path / "report").stat().st_mode) == 0o777 & ~umask


@pytest.mark.slow
def test_workers_of_a_killed_eval_exit_quietly_and_soon(tmp_path):
    """SIGKILL of `xpgrl eval`: its workers notice within a second and leave without a BrokenPipeError traceback."""
    out = tmp_path / "records"
    argv = [sys.executable, "-m", "xpgrl_cli", "eval", "--agent", "random", "--objects", "3", "--scenes", "12",
            "--workers", "2", "--image-size", "160x120", "--no-progress", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 240
        while not (out / "episodes.csv").is_file() or len((out / "episodes.csv").read_text().splitlines()) < 2:
            assert process.poll() is None and time.monotonic() < deadline, process.stderr.read() if process.stderr else ""
            time.sleep(0.2)
        time.sleep(1.0)  # the workers are in their next episodes
        process.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        err = process.stderr.read()  # EOF once every worker holding the pipe has exited
        quiet_after = time.monotonic() - killed
    finally:
        process.kill()
        process.wait()
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert quiet_after < 3.0, f"the workers outlived their parent by {quiet_after:.1f} s"


# Fault 2: checkpoint and grasp-model configs are bounded before anything is built.
SHIPPED = Path(__file__).resolve().parents[1] / "agents" / "checkpoints"


def edited_copy(source: Path, folder: Path, old: str, new: str) -> Path:
    """A copy of checkpoint folder `source` whose config.json has each `old` replaced by `new` (as text: 1e400 stays)."""
    import shutil

    shutil.copytree(source, folder)
    text = (folder / "config.json").read_text()
    assert old in text, old
    (folder / "config.json").write_text(text.replace(old, new))
    return folder


NET_ARCH = '"pi": [\n        64,'
CHANNELS = 3  # the shipped xpgrl's observation: ODM, target mask and the motions-left plane
OBS_SHAPE = f'"shape": [\n      {CHANNELS},\n      120,'
PPO_CASES = {
    "net_arch width": (NET_ARCH, '"pi": [\n        1000000000000,',
                       "network.net_arch.pi[0] must be a whole number between 1 and 4,096"),
    "net_arch of floats": (NET_ARCH, '"pi": [\n        64.5,', "network.net_arch.pi[0] must be a whole number"),
    "observation side": (OBS_SHAPE, f'"shape": [\n      {CHANNELS},\n      1000000000000,',
                         "observation.shape[1] must be a whole number between 1 and 1,920"),
    "image too small": (OBS_SHAPE, f'"shape": [\n      {CHANNELS},\n      12,', "sides of at least 36 for PaperCNN"),
    "many parameters": ('[\n        64,\n        64\n      ]', '[\n        4096,\n        4096\n      ]',
                        "parameters, more than 67,108,864"),
    "num_timesteps 1e400": ('"num_timesteps": 10048', '"num_timesteps": 1e400',
                            "num_timesteps must be a whole number between 0 and 1,000,000,000, got inf"),
    "rollout_steps 0": ('"rollout_steps": 64', '"rollout_steps": 0',
                        "ppo.rollout_steps must be a whole number between 2 and 4,096"),
    "learning rate NaN": ('"learning_rate": 0.0003', '"learning_rate": NaN',
                          "ppo.learning_rate must be a number between 0 and 1"),
    "actions": ('"shape": [\n      2\n    ]', '"shape": [\n      1000000000000\n    ]',
                "action.shape[0] must be a whole number between 1 and 64"),
    "scorer folder": ('"scorer": "learned"', '"scorer": "/nonexistent/model"',
                      "perception.scorer is not analytic, learned or a grasp model"),
}


@pytest.mark.parametrize("case", PPO_CASES)
def test_a_ppo_config_out_of_bounds_is_refused_before_anything_is_built(tmp_path, monkeypatch, case):
    from agents.common import checkpoint as module
    from agents.common.checkpoint import CheckpointError, load_checkpoint

    old, new, message = PPO_CASES[case]
    folder = edited_copy(SHIPPED / "xpgrl", tmp_path / "ckpt", old, new)
    monkeypatch.setattr(module, "build_model", lambda *args, **kwargs: pytest.fail("the model was built"))
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(folder, "xpgrl")
    assert message in str(error.value) and str(folder / "config.json") in str(error.value)
    assert "\n" not in str(error.value)


def test_the_shipped_configs_are_within_the_bounds():
    import json

    from agents.common.checkpoint import check_config, check_perception
    from agents.common.module_checkpoint import check_networks
    from agents.pixelwise.networks import build_network

    for folder in sorted(SHIPPED.iterdir()):
        config = json.loads((folder / "config.json").read_text())
        if config["policy"] == "ActorCriticPolicy":
            check_config(folder / "config.json", config)
            check_perception(folder / "config.json", config.get("perception"))
        else:
            check_networks(folder / "config.json", config["networks"], build_network)


@pytest.mark.parametrize("command", [["eval", *FAST_EVAL], ["demo", "--objects", "3", "--image-size", "160x120"]])
@pytest.mark.parametrize("case", ["net_arch width", "num_timesteps 1e400", "rollout_steps 0"])
def test_a_checkpoint_out_of_bounds_is_one_line_exit_2(tmp_path, capsys, command, case):
    old, new, message = PPO_CASES[case]
    folder = edited_copy(SHIPPED / "xpgrl", tmp_path / "ckpt", old, new)
    code, _, err = run([command[0], "--agent", "xpgrl", "--checkpoint", str(folder), *command[1:],
                        "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and message in one_line(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("old, new, message", [
    ('"width": 48', '"width": 1000000000000', "networks.qmap.kwargs.width must be a whole number between 1 and 4,096"),
    ('"hidden": 32', '"hidden": 1e400', "networks.qmap.kwargs.hidden must be a whole number"),
    ('"width": 48', '"width": 4096', "parameters, more than 67,108,864"),
], ids=["width", "hidden inf", "parameters"])
def test_a_pixelwise_config_out_of_bounds_is_refused_before_anything_is_built(tmp_path, old, new, message):
    from agents.common.checkpoint import CheckpointError
    from agents.common.module_checkpoint import load_modules
    from agents.pixelwise.networks import build_network

    folder = edited_copy(SHIPPED / "vpg", tmp_path / "ckpt", old, new)
    built = []

    def build(spec):
        import torch

        if torch.empty(0).device.type != "meta":  # a real build, not the count on the meta device
            built.append(spec)
        return build_network(spec)

    with pytest.raises(CheckpointError, match="config.json") as error:
        load_modules(folder, "vpg", build)
    assert message in str(error.value) and not built


GRASP_MODEL = Path(__file__).resolve().parents[1] / "perception" / "models" / "grasp_quality"


@pytest.mark.parametrize("old, new, message", [
    ('"width": 16', '"width": 1000000000000', "width must be a whole number between 1 and 1024"),
    ('"hidden": 64', '"hidden": 0', "hidden must be a whole number between 1 and 1024"),
    ('"width": 16', '"width": 1024', "parameters, more than 67,108,864"),
    ('"platt_slope": 0.', '"platt_slope": NaN, "unused": 0.', "platt_slope must hold numbers"),
], ids=["width", "hidden 0", "parameters", "platt NaN"])
def test_a_grasp_model_config_out_of_bounds_is_refused_before_the_network_is_built(tmp_path, monkeypatch, old, new,
                                                                                  message):
    from perception import grasp_model
    from perception.grasp_model import GraspModelError, load_scorer

    folder = edited_copy(GRASP_MODEL, tmp_path / "model", old, new)
    if "unused" in new:  # NaN replaces the slope's digits: drop the rest of the number
        text = (folder / "config.json").read_text()
        start = text.index('"unused": 0.')
        end = text.index(",", start)
        (folder / "config.json").write_text(text[:start - 2] + text[end:])
    real = grasp_model.GraspQualityNet

    def guarded(*args, **kwargs):
        import torch

        assert torch.empty(0).device.type == "meta", "the network was built before its config was checked"
        return real(*args, **kwargs)

    monkeypatch.setattr(grasp_model, "GraspQualityNet", guarded)
    with pytest.raises(GraspModelError) as error:
        load_scorer(folder)
    assert message in str(error.value) and "\n" not in str(error.value)


# Fault 3: a --scorer that is not a grasp model is refused at start-up, before any episode.
def test_a_scorer_that_is_not_a_grasp_model_is_refused_at_start_up(tmp_path, capsys):
    (tmp_path / "not-a-model").mkdir()
    (tmp_path / "not-a-model" / "notes.txt").write_text("hello")
    code, _, err = run(["eval", "--agent", "fixed-threshold", "--scorer", str(tmp_path / "not-a-model"), *FAST_EVAL,
                        "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "holds no grasp model" in one_line(err)
    assert not (tmp_path / "out").exists()


def test_a_scorer_whose_config_is_out_of_bounds_is_refused_at_start_up(tmp_path, capsys):
    folder = edited_copy(GRASP_MODEL, tmp_path / "model", '"width": 16', '"width": 1000000000000')
    code, _, err = run(["eval", "--agent", "fixed-threshold", "--scorer", str(folder), *FAST_EVAL,
                        "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "width must be a whole number between 1 and 1024" in one_line(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_two_worker_eval_ends_without_open3d_memory_statistics(tmp_path):
    """Workers close their envs at exit: open3d's teardown would otherwise print its memory statistics."""
    argv = [sys.executable, "-m", "xpgrl_cli", "eval", "--agent", "random", "--objects", "3", "--scenes", "2",
            "--workers", "2", "--image-size", "160x120", "--no-progress", "--out", str(tmp_path / "records")]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    result = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=280)
    assert result.returncode == 0, result.stderr
    assert "Open3D" not in result.stdout + result.stderr  # its teardown prints on stdout
