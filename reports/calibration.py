"""Do grasp scores mean something? AUROC, Brier score, a reliability table and plot, a logistic refit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U with tied ranks averaged); NaN without both classes."""
    scores, labels = np.asarray(scores, dtype=np.float64), np.asarray(labels, dtype=bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    start = 0
    for end in range(1, len(scores) + 1):  # average ranks over runs of equal scores
        if end == len(scores) or sorted_scores[end] != sorted_scores[start]:
            ranks[order[start:end]] = (start + end + 1) / 2
            start = end
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def brier(scores: np.ndarray, labels: np.ndarray) -> float:
    """Mean squared error of the scores as probabilities."""
    return float(np.mean((np.asarray(scores, dtype=np.float64) - np.asarray(labels, dtype=np.float64)) ** 2))


def reliability(scores: np.ndarray, labels: np.ndarray, bins: int = 10) -> pd.DataFrame:
    """Per score bin: how many attempts, their mean score and their actual success rate."""
    scores, labels = np.asarray(scores, dtype=np.float64), np.asarray(labels, dtype=np.float64)
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(scores, edges[1:-1]), 0, bins - 1)
    rows = []
    for b in range(bins):
        m = which == b
        rows.append({"bin_lo": edges[b], "bin_hi": edges[b + 1], "n": int(m.sum()),
                     "mean_score": float(scores[m].mean()) if m.any() else np.nan,
                     "success_rate": float(labels[m].mean()) if m.any() else np.nan})
    return pd.DataFrame(rows)


def expected_calibration_error(scores: np.ndarray, labels: np.ndarray, bins: int = 10) -> float:
    """Attempt-weighted mean |mean score - success rate| over equal-width score bins (`reliability`)."""
    table = reliability(scores, labels, bins)
    filled = table[table.n > 0]
    return float((filled.n * (filled.mean_score - filled.success_rate).abs()).sum() / max(int(filled.n.sum()), 1))


def plot_reliability(table: pd.DataFrame, path: Path, title: str) -> None:
    """Binned score vs success rate, the diagonal for reference, bar widths showing counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, hist) = plt.subplots(2, 1, figsize=(5, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    filled = table[table.n > 0]
    ax.plot([0, 1], [0, 1], "--", color="grey", label="perfect calibration")
    ax.plot(filled.mean_score, filled.success_rate, "o-", color="tab:blue", label="grasp scorer")
    ax.set_ylabel("simulated lift success rate")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left")
    hist.bar((table.bin_lo + table.bin_hi) / 2, table.n, width=0.09, color="tab:blue")
    hist.set_xlabel("predicted grasp score")
    hist.set_ylabel("attempts")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fit_logistic(features: np.ndarray, labels: np.ndarray, l2: float = 1e-2,
                 iterations: int = 50) -> tuple[np.ndarray, float]:
    """L2-regularised logistic regression by Newton's method: (weights, bias)."""
    x = np.column_stack([np.asarray(features, dtype=np.float64), np.ones(len(features))])
    y = np.asarray(labels, dtype=np.float64)
    theta = np.zeros(x.shape[1])
    penalty = np.full(x.shape[1], l2)
    penalty[-1] = 0.0  # the bias is not shrunk
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-x @ theta))
        grad = x.T @ (p - y) + penalty * theta
        hess = (x * (p * (1 - p))[:, None]).T @ x + np.diag(penalty) + 1e-9 * np.eye(x.shape[1])
        step = np.linalg.solve(hess, grad)
        theta -= step
        if np.abs(step).max() < 1e-8:
            break
    return theta[:-1], float(theta[-1])
