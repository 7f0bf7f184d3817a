"""The off-policy trainer's Q-learning steps in a child process, beside the motions on the other core.

On a thread (VPG's released code uses one) the learning step and the env step share the interpreter lock:
PyBullet and the raycast camera's numpy hold it, so on two cores a motion took longer with the overlap than
without it. Here the learners run in a forked child. Their networks' parameters are in shared memory
(`Module.share_memory`), so the child's optimizer steps are the weights the parent decides with. The
optimizers' state and the replay buffers live in the child, and the parent asks for them only to write a
checkpoint.

The ordering is the thread's: `submit` starts one transition's step and `result` waits for it, so the
parent never reads the weights while the child writes them. The child does the same operations in the same
order, with one torch thread and its own replay generator, so a run's weights and replay are bit for bit
those of the thread version.
"""

from __future__ import annotations

import multiprocessing
import traceback
from collections.abc import Mapping
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import torch

from agents.common.qlearning import Learner
from agents.common.replay import ReplayBuffer

Rows = dict[str, list[dict[str, Any]]]
Stats = dict[str, list[float]]


class LearnerProcessError(RuntimeError):
    """The child process failed (its traceback is the message) or is gone."""


def learn_rows(learners: Mapping[str, Learner], rows: Rows, rng: np.random.Generator) -> Stats:
    """One transition's rows into each network's replay and one Q-learning step each; the log's statistics."""
    totals: Stats = {}
    for name, learner_rows in rows.items():
        learner = learners[name]
        new = [learner.buffer.add(**row) for row in learner_rows]
        for key, value in learner.learn(new, rng).items():
            totals.setdefault(f"train/{name}_{key}", []).append(value)
        totals.setdefault(f"train/{name}_reward", []).append(float(learner_rows[0]["reward"]))
    return totals


class LearnerProcess:
    """`learners` (with their replay and optimizer state as they are now) served by a forked child process."""

    def __init__(self, learners: Mapping[str, Learner], rng: np.random.Generator) -> None:
        for learner in learners.values():
            learner.network.share_memory()  # in place: the optimizers keep their parameters
        context = multiprocessing.get_context("fork")  # the child inherits the learners: nothing is pickled
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, dict(learners), rng), daemon=True,
                                       name="xpgrl-learner")
        self.process.start()
        child.close()
        self.busy = False

    def submit(self, rows: Rows) -> None:
        """Start the step on one transition's rows (after the last one's result was taken)."""
        assert not self.busy, "the previous step's result was not taken"
        self.connection.send(("learn", rows))
        self.busy = True

    def result(self) -> Stats:
        """Wait for the submitted step; its statistics."""
        assert self.busy, "no step was submitted"
        self.busy = False
        return self._reply()

    def state(self) -> dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]]:
        """Each learner's optimizer state dict and replay columns, as the child has them (nothing pending)."""
        assert not self.busy, "a step is still running"
        self.connection.send(("state", None))
        return self._reply()

    def close(self) -> None:
        """Stop the child (at once if it is mid-step)."""
        if self.process.is_alive() and not self.busy:
            try:
                self.connection.send(("stop", None))
                self.process.join(timeout=30)
            except (BrokenPipeError, EOFError, OSError):
                pass
        if self.process.is_alive():
            self.process.terminate()
            self.process.join()
        self.connection.close()

    def _reply(self) -> Any:
        try:
            kind, payload = self.connection.recv()
        except EOFError as error:
            raise LearnerProcessError(f"the learner process ended (exit code {self.process.exitcode})") from error
        if kind == "error":
            raise LearnerProcessError(f"the learner process failed:\n{payload}")
        return payload


def _serve(connection: Connection, learners: dict[str, Learner], rng: np.random.Generator) -> None:
    """The child's loop: learn, report state, or stop, one request at a time."""
    torch.set_num_threads(1)  # as the parent: the same kernels, the same bits
    while True:
        try:
            kind, payload = connection.recv()
        except EOFError:  # the parent is gone
            return
        try:
            if kind == "stop":
                return
            if kind == "learn":
                reply: Any = learn_rows(learners, payload, rng)
            else:
                reply = {name: (_as_arrays(learner.optimizer.state_dict()), learner.buffer.tensors())
                         for name, learner in learners.items()}
            connection.send(("ok", reply))
        except BaseException:  # noqa: BLE001 - the parent re-raises it with this traceback
            connection.send(("error", traceback.format_exc()))
            return


def restore(learner: Learner, optimizer_state: dict[str, Any], replay: dict[str, np.ndarray]) -> None:
    """Put a child's optimizer state and replay into the parent's copy of `learner` (before a checkpoint)."""
    learner.optimizer.load_state_dict(_as_tensors(optimizer_state))
    learner.buffer = ReplayBuffer.from_tensors(replay, learner.buffer.power)


# Tensors cross the pipe as numpy arrays (by value), not as torch's shared-memory handles.
def _as_arrays(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().numpy().copy()
    if isinstance(value, dict):
        return {key: _as_arrays(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_as_arrays(item) for item in value)
    return value


def _as_tensors(value: Any) -> Any:
    if isinstance(value, np.ndarray):  # an optimizer's state holds tensors and plain numbers only
        return torch.from_numpy(value)
    if isinstance(value, dict):
        return {key: _as_tensors(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_as_tensors(item) for item in value)
    return value

