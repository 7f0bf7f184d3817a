"""Q-maps of a network over a heightmap: every rotation in one pass, or the executed pixels with gradients."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from agents.pixelwise.rotation import ROTATIONS, rotate, unrotate

ALL_ROTATIONS = list(range(ROTATIONS))


def q_maps(net: nn.Module, images: np.ndarray) -> np.ndarray:
    """(N, C, H, W) heightmaps -> (N, K, R, H, W) Q-maps: all N x R rotated maps in one forward pass."""
    images_t = torch.as_tensor(np.asarray(images, dtype=np.float32))
    n, _, height, width = images_t.shape
    rotations = ALL_ROTATIONS * n
    batch = images_t.repeat_interleave(ROTATIONS, dim=0)
    with torch.no_grad():
        maps = unrotate(net(rotate(batch, rotations)), rotations, height, width)  # (N * R, K, H, W)
    return maps.reshape(n, ROTATIONS, -1, height, width).transpose(1, 2).numpy()


def q_at(net: nn.Module, images: np.ndarray, branch: np.ndarray, rotation: np.ndarray, row: np.ndarray,
         col: np.ndarray) -> torch.Tensor:
    """Q of each executed action (n,), with gradients: each map is seen at its own rotation only."""
    images_t = torch.as_tensor(np.asarray(images, dtype=np.float32))
    height, width = images_t.shape[-2:]
    rotations = [int(r) for r in rotation]
    maps = unrotate(net(rotate(images_t, rotations)), rotations, height, width)  # (n, K, H, W)
    index = torch.arange(len(rotations))
    return maps[index, torch.as_tensor(branch, dtype=torch.long), torch.as_tensor(row, dtype=torch.long),
                torch.as_tensor(col, dtype=torch.long)]
