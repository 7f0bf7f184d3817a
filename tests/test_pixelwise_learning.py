"""The parts every pixel-wise baseline learns with: Q-map networks, batched rotations, replay, exploration."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.common.replay import EpsilonSchedule, ReplayBuffer
from agents.pixelwise.base import branch_masks, compact, expand
from agents.pixelwise.networks import NETWORKS, HighLevelQNet, MobileQNet, TwoStreamQNet, build_network
from agents.pixelwise.observation import CHANNELS, GRID
from agents.pixelwise.qmaps import q_at, q_maps
from agents.pixelwise.rotation import ROTATIONS, padded_size


@pytest.mark.parametrize("cls, branches", [(TwoStreamQNet, 2), (MobileQNet, 3)])
def test_q_map_networks_give_one_map_per_branch_at_input_size(cls, branches):
    torch.manual_seed(0)
    net = cls(branches)
    size = padded_size(GRID)
    assert net(torch.rand(5, len(CHANNELS), size, size)).shape == (5, branches, size, size)
    images = np.random.default_rng(0).random((2, len(CHANNELS), GRID, GRID)).astype(np.float32)
    maps = q_maps(net, images)
    assert maps.shape == (2, branches, ROTATIONS, GRID, GRID)
    # The executed-pixel read with gradients agrees with the all-rotations pass.
    q = q_at(net, images, np.array([branches - 1, 0]), np.array([3, 11]), np.array([10, 70]), np.array([40, 5]))
    assert q.requires_grad
    assert q.detach().numpy() == pytest.approx([maps[0, branches - 1, 3, 10, 40], maps[1, 0, 11, 70, 5]], abs=1e-5)
    assert sum(p.numel() for p in net.parameters()) < 500_000  # trainable from scratch on a CPU


def test_high_level_network_and_the_closed_list_of_classes():
    assert HighLevelQNet(7, 2)(torch.zeros(4, 7)).shape == (4, 2)
    assert isinstance(build_network({"class": "MobileQNet", "kwargs": {"branches": 3}}), MobileQNet)
    with pytest.raises(ValueError, match="unknown network 'os.system'"):
        build_network({"class": "os.system", "kwargs": {}})
    with pytest.raises(ValueError, match="plain numbers"):
        build_network({"class": "TwoStreamQNet", "kwargs": {"branches": "2"}})
    assert set(NETWORKS) == {"TwoStreamQNet", "MobileQNet", "HighLevelQNet"}


def test_epsilon_schedule_is_vpgs():
    schedule = EpsilonSchedule()
    assert schedule(0) == 0.5
    assert schedule(1000) == pytest.approx(0.5 * 0.9998 ** 1000)
    assert schedule(10_000) == 0.1  # the floor: 0.5 * 0.9998^t falls below 0.1 after ~8,000 steps
    values = [schedule(t) for t in range(0, 12_000, 500)]
    assert all(a >= b for a, b in zip(values, values[1:]))


def test_replay_prefers_surprising_rows_but_keeps_every_row_reachable():
    buffer = ReplayBuffer(capacity=50)
    for i in range(50):
        buffer.add(surprise=float(i), value=np.float32(i))
    rng = np.random.default_rng(0)
    drawn = np.concatenate([buffer.sample(1, rng) for _ in range(4000)])
    counts = np.bincount(drawn, minlength=50)
    assert counts[40:].sum() > 2.5 * counts[:10].sum()  # power-law over ranks: surprising rows replayed most
    assert (counts > 0).mean() > 0.8
    assert len(set(buffer.sample(5, rng, exclude=49))) == 5 and 49 not in buffer.sample(49, rng, exclude=49)
    buffer.update(np.array([0]), np.array([1000.0]))  # the least surprising row becomes the most surprising
    after = np.bincount(np.concatenate([buffer.sample(1, rng) for _ in range(4000)]), minlength=50)
    assert counts[0] < 5 and after[0] > 40


def test_replay_overwrites_the_oldest_and_round_trips_through_tensors():
    buffer = ReplayBuffer(capacity=3)
    for i in range(5):
        buffer.add(surprise=0.1 * i, value=np.float32(i), image=np.full((2, 2), i, np.uint8))
    assert len(buffer) == 3 and sorted(buffer.rows(np.arange(3))["value"]) == [2.0, 3.0, 4.0]
    copy = ReplayBuffer.from_tensors(buffer.tensors())
    assert (copy.size, copy.next) == (buffer.size, buffer.next)
    assert all(np.array_equal(copy.columns[k], buffer.columns[k]) for k in buffer.columns)
    assert np.array_equal(copy.surprise, buffer.surprise)
    with pytest.raises(ValueError, match="columns"):
        buffer.add(value=np.float32(1))


def test_compact_replay_images_keep_what_the_network_sees():
    rng = np.random.default_rng(1)
    image = np.zeros((len(CHANNELS), GRID, GRID), np.float32)
    image[:3] = np.round(rng.random((3, GRID, GRID)) * 255) / 255
    image[3] = rng.random((GRID, GRID)) * 1.5  # up to 22 cm tall
    image[4:] = rng.random((2, GRID, GRID)) > 0.5
    back = expand(compact(image))
    assert back[:3] == pytest.approx(image[:3], abs=1e-6) and back[4:] == pytest.approx(image[4:])
    assert back[3] == pytest.approx(image[3], abs=0.0005 / 0.15 + 1e-6)  # 1 mm steps


def test_branch_masks_keep_each_primitive_to_cells_it_can_use():
    image = np.zeros((len(CHANNELS), GRID, GRID), np.float32)
    image[5, :, :40] = 1.0  # seen: the left half
    image[3, 10:20, 10:20] = 0.05 / 0.15  # a 5 cm tall object ...
    image[4, 10:15, 10:20] = 1.0  # ... half of it the target
    grasp, push, remove = branch_masks(image, ("grasp", "push", "remove"))
    assert grasp.sum() == 100 and push.sum() == GRID * 40 and remove.sum() == 50
    assert not remove[10:15].any() and remove[15:20, 10:20].all()
    empty = np.zeros_like(image)
    assert branch_masks(empty, ("grasp",)).all()  # nothing seen at all: every cell, never an empty mask
