"""Fitting the learned grasp scorer on collected attempts (`envs.grasp_data`), deterministically from a seed.

Scenes, never single attempts, are split by `(31 * scene + objects) % 10`: 0-7 train the network,
8 chooses the epoch (early stopping) and fits the Platt scaling, 9 is held out for the figures.
Training augments each patch with its half-turn about the approach axis (the two fingers swapped),
which leaves a parallel-jaw grasp unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from perception.grasp_model import GraspQualityNet, LearnedGraspScorer, ModelConfig


@dataclass(frozen=True)
class FitSettings:
    """Optimiser and schedule."""

    epochs: int = 60
    batch_size: int = 128
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    patience: int = 10
    """Epochs without a better calibration-split loss before stopping."""
    width: int = 16
    hidden: int = 64


def split_masks(scenes: np.ndarray, objects: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks of the train / calibration / held-out attempts, by scene (object count and index)."""
    key = (31 * scenes.astype(np.int64) + objects) % 10
    return {"train": key < 8, "calibration": key == 8, "held_out": key == 9}


def fit_scorer(data: dict[str, np.ndarray], seed: int = 0,
               settings: FitSettings = FitSettings()) -> tuple[LearnedGraspScorer, dict[str, float | int]]:
    """Train, early-stop and Platt-scale on `data` (from `envs.grasp_data.load_shards`); the scorer and a log."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    masks = split_masks(data["scene"], data["objects"])
    if not all(mask.any() for mask in masks.values()):
        raise ValueError("too few scenes for the train, calibration and held-out splits (collect more)")
    images = torch.as_tensor(data["image"].astype(np.float32))
    scalars = torch.as_tensor(data["scalars"].astype(np.float32))
    labels = torch.as_tensor(data["lifted"].astype(np.float32))
    train = np.flatnonzero(masks["train"])
    calib = torch.as_tensor(np.flatnonzero(masks["calibration"]))
    net = GraspQualityNet(width=settings.width, hidden=settings.hidden)
    optimiser = torch.optim.Adam(net.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    loss_fn = nn.BCEWithLogitsLoss()
    best_loss, best_state, best_epoch, stale = np.inf, None, 0, 0
    for epoch in range(settings.epochs):
        net.train()
        rng.shuffle(train)
        for start in range(0, len(train), settings.batch_size):
            batch = torch.as_tensor(train[start:start + settings.batch_size])
            x = images[batch]
            turn = torch.as_tensor(rng.uniform(size=len(batch)) < 0.5)
            x = torch.where(turn[:, None, None, None], torch.flip(x, dims=(2, 3)), x)  # half-turn about the approach
            optimiser.zero_grad()
            loss = loss_fn(net(x, scalars[batch]), labels[batch])
            loss.backward()
            optimiser.step()
        net.eval()
        with torch.no_grad():
            calib_loss = float(loss_fn(net(images[calib], scalars[calib]), labels[calib]))
        if calib_loss < best_loss - 1e-4:
            best_loss, best_epoch, stale = calib_loss, epoch + 1, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            stale += 1
            if stale >= settings.patience:
                break
    assert best_state is not None
    net.load_state_dict(best_state)
    scorer = LearnedGraspScorer(net, ModelConfig(width=settings.width, hidden=settings.hidden))
    slope, offset = platt_fit(scorer.logits(data["image"][calib.numpy()], data["scalars"][calib.numpy()]),
                           data["lifted"][calib.numpy()])
    scorer = LearnedGraspScorer(net, ModelConfig(width=settings.width, hidden=settings.hidden,
                                                 platt_slope=slope, platt_offset=offset))
    log = {"epochs_run": epoch + 1, "best_epoch": best_epoch, "calibration_loss": round(best_loss, 5),
           **{f"{name}_attempts": int(mask.sum()) for name, mask in masks.items()}}
    return scorer, log


def platt_fit(logits: np.ndarray, labels: np.ndarray, l2: float = 1e-3, iterations: int = 50) -> tuple[float, float]:
    """Slope and offset of p = sigmoid(slope * logit + offset), by damped Newton's method on the log-loss.

    The step is halved until the loss falls: from the identity start, saturated probabilities make the
    Hessian tiny and a full Newton step overshoots and diverges.
    """
    x = np.column_stack([logits, np.ones_like(logits)])
    y = labels.astype(np.float64)

    def loss(w: np.ndarray) -> float:
        z = x @ w
        return float(np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * l2 * w @ w)

    w = np.array([1.0, 0.0])
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(x @ w)))
        gradient = x.T @ (p - y) + l2 * w
        hessian = (x * (p * (1 - p))[:, None]).T @ x + l2 * np.eye(2)
        step, current = np.linalg.solve(hessian, gradient), loss(w)
        while loss(w - step) > current and np.abs(step).max() > 1e-12:
            step = step / 2
        w = w - step
        if np.abs(step).max() < 1e-10:
            break
    return float(w[0]), float(w[1])
