"""Off-policy training of the pixel-wise baselines (VPG, HPL, MPGNet), written once for all of them.

One env, one transition per step: the agent decides with VPG's exploration (epsilon(t) =
max(0.5 * 0.9998^t, 0.1)), the motion runs, the agent turns the transition into replay rows for each
of its networks (`QMapAgent.samples`), and each network takes one Q-learning step on the new rows
plus surprise-prioritised replayed ones (`agents.common.qlearning.Learner`).

As in VPG's released code (main.py runs the motion in one thread while the other trains on the
transition before it), the Q-learning step on transition t-1 runs while motion t is executed: decision t
sees the weights after transition t-2. The step runs in a child process (`agents.runners.learner_process`:
on a thread it would share the interpreter lock with the simulator and the camera), so the two cores of
the target machine work at once. Every step is joined before the motion's own replay rows are made and
before the next decision, and the learner draws its replay from its own generator, so a run is the same
on any machine and for any timing.

The run folder is the PPO path's (`agents.runners.run_folder`): `config.json`, `command.txt`,
`provenance.json`, `logs/from_XXXXXX/` (CSV and TensorBoard, SB3's logger), `checkpoints/step_XXXXXX/`
(the newest also holds Adam's state, the replay buffers and the trainer's counters, so the same
command resumes), `final/` (what gets shipped). Besides, `validation.csv` and `learning_curve.png`:
the greedy policy on a fixed validation suite (validation suite 1 by default, `perception.suites`) every
`validate_every` steps, step 0 included (the untrained networks), played frozen. The last three points
(those within three intervals of the end) have at least `Validation.final_episodes` episodes (100), so
their 95 % intervals (Wilson, drawn in the picture) can show a plateau; `plateau.json` in the run folder
says whether the last three still rise beyond their intervals (then: train on), and the run prints it.

Episodes play the PPO agents' training scenes: the training suite's pool of `TRAIN_SCENE_POOL` scene indices
per object count (`perception.suites`), from the shared scene cache, so every learned method trains on the
same piles and each is built once per retraining.

Checkpoints are taken at the end of an episode (the last one cuts its episode short at `steps`), so a
resumed session starts a new episode; episode k's object count and scene are drawn from (seed, k) and a
session's exploration from (seed, steps done), so a resumed run is deterministic too.
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from agents.common.checkpoint import OPTIMIZER
from agents.common.intervals import wilson_interval
from agents.common.module_checkpoint import REPLAY, TRAINER, load_training_state, save_modules
from agents.common.replay import EpsilonSchedule, ReplayBuffer
from agents.runners.learner_process import LearnerProcess, restore
from agents.runners.run_folder import (
    DEFAULT_OBJECTS,
    SESSION_SETTINGS,
    TrainingError,
    TrainResult,
    check_same_run,
    final_folder,
    git_commit,
    keep_resume_state_in,
    latest_checkpoint,
    library_versions,
    log_folder,
    no_trace_of_a_failed_start,
    previous_config,
    start_session,
    step_folder,
    with_sessions,
    write_provenance,
)
from perception.suites import TRAIN_SCENE_POOL, TRAIN_SUITE_SEED, VALIDATION_SUITE_SEED

VALIDATION_FILE = "validation.csv"
CURVE_FILE = "learning_curve.png"
PLATEAU_FILE = "plateau.json"


@dataclass(frozen=True)
class OffPolicyRunConfig:
    """What determines an off-policy run's result apart from its length: a resumed run must match it."""

    agent: str
    seed: int
    """Seeds the networks' initialisation, exploration and the training scenes."""
    num_objects: tuple[int, ...]
    suite_seed: int
    env_options: dict[str, Any] = field(default_factory=dict)
    epsilon: EpsilonSchedule = EpsilonSchedule()
    trainer: str = "offpolicy"
    scene_pool: int | None = TRAIN_SCENE_POOL
    """Scene indices per object count the episodes draw from: the PPO agents' pool (`perception.suites`)."""

    def as_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


@dataclass(frozen=True)
class Validation:
    """The fixed validation suite the learning curve is measured on."""

    every: int = 500
    """Training steps between validations (0: only at the start and the end)."""
    objects: tuple[int, ...] = (5, 10, 15, 20)
    scenes: int = 3
    """Scenes 0..scenes-1 at each object count (0: no validation at all)."""
    suite_seed: int = VALIDATION_SUITE_SEED
    final_episodes: int = 100
    """Episodes at least of each of the last three points (scenes 0..ceil(final_episodes / counts)-1 per count)."""

    def scenes_at(self, step: int, steps: int) -> int:
        """Scenes per object count of the point at `step` of a `steps`-step run: more for the last three."""
        if not self.scenes:
            return 0
        last_three = step >= steps or (self.every > 0 and steps - step < 3 * self.every)
        return max(self.scenes, -(-self.final_episodes // len(self.objects))) if last_three else self.scenes


def episode_seed(seed: int, episode: int) -> int:
    """The env seed of training episode `episode` (its object count and scene are drawn from it)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def train_offpolicy(agent_name: str, steps: int, seed: int, out_dir: Path, num_objects: Sequence[int] = DEFAULT_OBJECTS,
                    suite_seed: int = TRAIN_SUITE_SEED, checkpoint_every: int = 250,
                    env_options: dict[str, Any] | None = None, validation: Validation = Validation(),
                    progress: bool = False, command: str | None = None) -> TrainResult:
    """Train `agent_name` for `steps` motions in total into `out_dir` (resuming what is there)."""
    from agents.registry import agent_class
    from envs.scenes import MAX_OBJECTS

    out_dir = Path(out_dir)
    git_commit()  # pinned now: the code this run started from
    if steps < 1 or checkpoint_every < 1:
        raise TrainingError(f"steps and the checkpoint interval must be >= 1, got {steps} and {checkpoint_every}")
    if seed < 0 or suite_seed < 0:
        raise TrainingError(f"seeds must be >= 0, got seed {seed}, suite seed {suite_seed}")
    if not num_objects or any(not 1 <= n <= MAX_OBJECTS for n in num_objects):
        raise TrainingError(f"object counts must be between 1 and {MAX_OBJECTS}, got {list(num_objects)}")
    if validation.scenes < 0 or validation.every < 0:
        raise TrainingError(f"validation scenes and interval must be >= 0, got {validation.scenes}, {validation.every}")
    config = OffPolicyRunConfig(agent_name, seed, tuple(int(n) for n in num_objects), suite_seed, dict(env_options or {}))
    previous = previous_config(out_dir, (*SESSION_SETTINGS, "validation"))
    check_same_run(out_dir, previous, config.as_json())
    command = command or f"agents.runners.offpolicy.train_offpolicy({agent_name!r}, steps={steps}, seed={seed})"
    session = {"steps": steps, "checkpoint_every": checkpoint_every, "validation": asdict(validation)}
    created = start_session(out_dir, config.as_json(), session, command)
    with no_trace_of_a_failed_start(out_dir, previous is not None, created):
        return _Session(config, agent_class(agent_name), out_dir, command, validation).run(steps, checkpoint_every, progress)


class _Session:
    """One call's worth of training: the agent, its learners, the env, counters, logs."""

    def __init__(self, config: OffPolicyRunConfig, agent_cls: type, out_dir: Path, command: str,
                 validation: Validation) -> None:
        self.config, self.agent_cls, self.out_dir, self.command, self.validation = config, agent_cls, out_dir, command, validation
        self.start = time.perf_counter()
        latest = latest_checkpoint(out_dir)
        self.resumed_from = 0 if latest is None else latest[0]
        record = None if latest is None else latest[1] / "provenance.json"
        self.previous_provenance = json.loads(record.read_text()) if record is not None and record.is_file() else None
        if latest is None:
            self.agent = agent_cls(seed=config.seed, untrained=True, frozen=True)  # validation plays it frozen
            self.learners = self.agent.learners()
            self.counters = {"step": 0, "episode": 0, "previous_wall_time_s": 0.0}
        else:
            self.agent = agent_cls(checkpoint=latest[1], seed=config.seed, frozen=True)
            self.learners = self.agent.learners()
            replay, self.counters = load_training_state(latest[1], {n: lr.optimizer for n, lr in self.learners.items()})
            for name, learner in self.learners.items():
                if name in replay:
                    learner.buffer = ReplayBuffer.from_tensors(replay[name], learner.buffer.power)
        for net in self.agent.networks.values():
            net.train()
        # Exploration (this process) and replay sampling (the learner process) each draw from their own generator.
        self.rng = np.random.default_rng([config.seed, self.resumed_from])
        self.replay_rng = np.random.default_rng([config.seed, self.resumed_from, 1])
        self.successes: deque[bool] = deque(maxlen=100)
        self.totals: dict[str, list[float]] = {}
        """Learning statistics joined since the last log row."""
        self.pending: dict[str, list[dict[str, Any]]] | None = None
        """Replay rows of the last transition, not learned from yet."""
        self.learner: LearnerProcess | None = None
        """The learners' child process while `run` runs (it holds their optimizer state and replay)."""

    # The loop.
    def run(self, steps: int, checkpoint_every: int, progress: bool) -> TrainResult:
        from stable_baselines3.common.logger import configure

        from envs.mechanical_search_env import MechanicalSearchEnv

        step = int(self.counters["step"])
        if step >= steps:
            final = self.save(final=True)
            return TrainResult(self.out_dir, final, step, step, time.perf_counter() - self.start)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # the env and the small nets share a busy 2-core machine; repeatable too
        from envs.scene_cache import default_cache_folder

        self.learner = LearnerProcess(self.learners, self.replay_rng)  # forked before the env exists
        # The PPO agents' scenes, from the shared cache: each pile is built once per retraining, not per episode.
        cache = default_cache_folder() if self.config.scene_pool is not None else None
        env = self.agent.wrap(MechanicalSearchEnv(num_objects=self.config.num_objects, suite_seed=self.config.suite_seed,
                                                  scene_cache=cache, scene_pool=self.config.scene_pool,
                                                  **_env_options(self.config.env_options)))
        self.logger = configure(str(log_folder(self.out_dir, step)), ["csv", "tensorboard"])
        bar = _ProgressBar(steps, step) if progress else None
        try:
            if step == 0 and self.validation.scenes:
                self.validate(0, self.validation.scenes_at(0, steps))
            last_saved, last_validated = step, step
            while step < steps:
                step = self.episode(env, step, steps, bar)
                if step - last_validated >= self.validation.every > 0 and step < steps and self.validation.scenes:
                    self.validate(step, self.validation.scenes_at(step, steps))
                    last_validated = step
                if step - last_saved >= checkpoint_every and step < steps:
                    self.save()
                    last_saved = step
            if self.validation.scenes:
                self.validate(step, self.validation.scenes_at(step, steps))
                verdict = plateau(learning_curve(pd.read_csv(self.out_dir / VALIDATION_FILE)))
                (self.out_dir / PLATEAU_FILE).write_text(json.dumps(verdict, indent=2) + "\n")
                print(f"{self.config.agent}: {verdict['verdict']}")
            self.save()
            final = self.save(final=True)
        finally:
            self.learner.close()
            self.learner = None
            torch.set_num_threads(threads)
            if bar is not None:
                bar.close()
            env.close()
        return TrainResult(self.out_dir, final, step, self.resumed_from, time.perf_counter() - self.start)

    def episode(self, env: Any, step: int, steps: int, bar: _ProgressBar | None) -> int:
        """Play and learn from one training episode, cut short at `steps` in total; returns the step count."""
        from agents.pixelwise.base import Exploration

        episode = int(self.counters["episode"])
        self.start_learning()  # the previous episode's last transition, while this one's scene is set up
        env.reset(seed=episode_seed(self.config.seed, episode))
        done, motions = False, 0
        while not done:
            before = env.last
            epsilon = self.config.epsilon(step)
            self.join_learning()  # the decision sees every transition learned but the last one
            action, _ = self.agent.decide(before, Exploration(epsilon, self.rng, step))
            self.start_learning()  # the last transition, while this motion runs
            _, reward, terminated, truncated, info = env.step(action)
            # Rows now, in this thread, once the step has joined: `samples` reads what the agent kept of this
            # decision, and may run the networks (HPL's next features), which must not race the update.
            self.join_learning()
            self.pending = self.agent.samples(before, action, env.last, float(reward), info, bool(terminated))
            step += 1
            motions += 1
            done = terminated or truncated or step >= steps
            if bar is not None:
                bar.update(step, self.successes)
        if terminated or truncated:  # a cut-short episode has no outcome
            self.successes.append(bool(info["success"]))
        self.counters.update(step=step, episode=episode + 1)
        for key, values in self.totals.items():
            self.logger.record(key, float(np.mean(values)))
        self.totals = {}
        if self.successes:
            self.logger.record("rollout/success_rate", float(np.mean(self.successes)))
        self.logger.record("rollout/ep_motions", motions)
        self.logger.record("rollout/epsilon", self.config.epsilon(step))
        self.logger.record("time/episodes", episode + 1)
        self.logger.record("time/total_timesteps", step)
        self.logger.dump(step=step)
        return step

    # Learning, one transition behind the motions (module docstring).
    def start_learning(self) -> None:
        """Start the Q-learning steps on the pending transition's rows in the learner process (after the last)."""
        if self.pending is None:
            return
        self.join_learning()
        rows, self.pending = self.pending, None
        assert self.learner is not None
        self.learner.submit(rows)

    def join_learning(self) -> None:
        """Wait for the learner process's step, and keep its statistics for the log."""
        if self.learner is not None and self.learner.busy:
            for key, values in self.learner.result().items():
                self.totals.setdefault(key, []).extend(values)

    def flush_learning(self) -> None:
        """Learn from every transition played so far (before a validation or a checkpoint)."""
        self.start_learning()
        self.join_learning()

    # Validation.
    def validate(self, step: int, scenes: int) -> None:
        """The greedy policy on `scenes` scenes per count of the validation suite; rows appended to validation.csv,
        the curve redrawn."""
        from agents.runners.episode import run_episode
        from envs.mechanical_search_env import MechanicalSearchEnv
        from envs.scene_cache import default_cache_folder

        self.flush_learning()
        for net in self.agent.networks.values():
            net.eval()
        rows = []
        for objects in self.validation.objects:  # the same scenes at every point: built once, then from the cache
            env = MechanicalSearchEnv(num_objects=objects, suite_seed=self.validation.suite_seed,
                                      scene_cache=default_cache_folder(), **_env_options(self.config.env_options))
            try:
                for scene in range(scenes):
                    episode, _ = run_episode(self.agent, self.agent.wrap(env), objects, scene, self.validation.suite_seed)
                    rows.append({"step": step, "objects": objects, "scene": scene, "success": episode["success"],
                                 "motions": episode["motions"], "reason": episode["reason"]})
            finally:
                env.close()
        for net in self.agent.networks.values():
            net.train()
        path = self.out_dir / VALIDATION_FILE
        pd.DataFrame(rows).to_csv(path, mode="a", header=not path.exists(), index=False)
        curve = learning_curve(pd.read_csv(path))
        self.logger.record("validation/success_rate", float(curve.loc[step, "success_rate"]) / 100)
        self.logger.record("validation/mean_motions", float(curve.loc[step, "mean_motions"]))
        plot_learning_curve(curve, self.out_dir / CURVE_FILE, f"{self.config.agent}, seed {self.config.seed}: "
                            f"validation suite {self.validation.suite_seed}")

    # Checkpoints.
    def save(self, final: bool = False) -> Path:
        """A periodic checkpoint with everything needed to resume, or final/ with the networks only."""
        self.flush_learning()
        if self.learner is not None:  # the optimizers' state and the replay are the child's
            for name, (optimizer_state, replay) in self.learner.state().items():
                restore(self.learners[name], optimizer_state, replay)
        step = int(self.counters["step"])
        wall = float(self.counters.get("previous_wall_time_s", 0.0)) + time.perf_counter() - self.start
        record = with_sessions({"command": self.command, "agent": self.config.agent, "seed": self.config.seed,
                                "steps": step, "resumed_from": self.resumed_from, "trainer": "offpolicy",
                                "commit": git_commit(), "versions": library_versions(), "wall_time_s": round(wall, 3),
                                "date": pd.Timestamp.now(tz="UTC").isoformat(timespec="seconds")},
                               self.previous_provenance)
        write_provenance(self.out_dir, record)
        settings = self.agent.trainer_settings() | {"steps": step}
        if final:
            return save_modules(final_folder(self.out_dir), self.config.agent, self.agent.networks,
                                self.agent.network_configs(), settings, record)
        saved = save_modules(step_folder(self.out_dir, step), self.config.agent, self.agent.networks,
                             self.agent.network_configs(), settings, record,
                             optimizers={n: lr.optimizer for n, lr in self.learners.items()},
                             replay={n: lr.buffer.tensors() for n, lr in self.learners.items()},
                             trainer={"step": step, "episode": int(self.counters["episode"]), "previous_wall_time_s": wall})
        # Only the newest keeps what resuming needs.
        keep_resume_state_in(saved, [REPLAY, TRAINER, *(f"{n}.{OPTIMIZER}" for n in self.learners)])
        return saved


def _env_options(options: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}


def learning_curve(validation: pd.DataFrame) -> pd.DataFrame:
    """Per validation step: episodes, success rate (%) with its 95 % Wilson interval, and mean motions."""
    grouped = validation.groupby("step")
    curve = pd.DataFrame({"episodes": grouped.size(), "success_rate": 100 * grouped.success.mean(),
                          "mean_motions": grouped.motions.mean()})
    bounds = [wilson_interval(int(group.success.sum()), len(group)) for _, group in grouped]
    curve["success_low"], curve["success_high"] = [b[0] for b in bounds], [b[1] for b in bounds]
    return curve


def plateau(curve: pd.DataFrame, points: int = 3) -> dict[str, Any]:
    """Whether the last `points` validation points still rise beyond their 95 % intervals.

    Rising: the last point's success rate is above the upper end of the first of them's interval, or the
    first's rate below the lower end of the last's (either point's interval leaves the other's rate out).
    """
    last = curve.tail(points)
    first, end = last.iloc[0], last.iloc[-1]
    rising = len(last) == points and bool(end.success_rate > first.success_high or first.success_rate < end.success_low)
    rows = [{"step": int(step), "episodes": int(r.episodes), "success_rate": round(float(r.success_rate), 1),
             "interval": [round(float(r.success_low), 1), round(float(r.success_high), 1)],
             "mean_motions": round(float(r.mean_motions), 2)} for step, r in last.iterrows()]
    if len(last) < points:
        verdict = f"only {len(last)} validation point(s): no plateau can be judged"
    elif rising:
        verdict = (f"still rising over the last {points} validation points ({first.success_rate:.0f}% -> "
                   f"{end.success_rate:.0f}%, beyond their 95% intervals): train on")
    else:
        verdict = (f"flat within the 95% intervals over the last {points} validation points "
                   f"({', '.join(f'{r.success_rate:.0f}%' for r in last.itertuples())})")
    return {"rising": rising, "verdict": verdict, "points": rows}


def plot_learning_curve(curve: pd.DataFrame, path: Path, title: str) -> None:
    """Success rate (with its 95 % interval where the curve has one) and mean motions against training steps, one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, left = plt.subplots(figsize=(6, 3.5))
    left.plot(curve.index, curve.success_rate, "o-", color="tab:green", label="success %")
    if {"success_low", "success_high"} <= set(curve.columns):
        below = (curve.success_rate - curve.success_low).clip(lower=0)
        above = (curve.success_high - curve.success_rate).clip(lower=0)
        left.errorbar(curve.index, curve.success_rate, yerr=[below, above], fmt="none", ecolor="tab:green",
                      capsize=3, alpha=0.7, label="95% interval")
    left.set_xlabel("training steps (motions)")
    left.set_ylabel("success %", color="tab:green")
    left.set_ylim(0, 100)
    right = left.twinx()
    right.plot(curve.index, curve.mean_motions, "s--", color="tab:blue", label="mean motions")
    right.set_ylabel("mean motions", color="tab:blue")
    right.set_ylim(0, 10.5)
    sizes = sorted(set(int(n) for n in curve.episodes))
    left.set_title(f"{title} ({'/'.join(map(str, sizes))} episodes a point)", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


class _ProgressBar:
    """rich's bar on stderr, as the PPO path shows it."""

    def __init__(self, total: int, done: int) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(), TextColumn("steps"),
                            TimeRemainingColumn(), TextColumn("{task.description}"))
        self.task = self.bar.add_task("", total=total, completed=done)
        self.bar.start()

    def update(self, step: int, successes: deque[bool]) -> None:
        rate = f"success {100 * np.mean(successes):.0f}% of last {len(successes)}" if successes else ""
        self.bar.update(self.task, completed=step, description=rate)

    def close(self) -> None:
        self.bar.stop()
