"""The pixel-wise action layer: a cell and a rotation land where and at the angle they say."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.pixelwise.actions import PUSH_LENGTH, PixelAction, decode
from agents.pixelwise.observation import GRID, RESOLUTION, cell_position, observe
from agents.pixelwise.rotation import ROTATIONS, angle, rotate, unrotate
from envs.primitives import GraspCommand, InfeasibleCommand, PushCommand, RemoveCommand, execute
from tests.sim_worlds import place


def _cell(x: float, y: float) -> tuple[int, int]:
    return int((y + 0.25) / RESOLUTION), int((x + 0.25) / RESOLUTION)


def _short_side_rotation(world, object_id: int) -> int:
    """Rotation 0 (closing along x) if the box is narrower along x, else rotation 4 (90 degrees, along y)."""
    lo, hi = world.sim.client.getAABB(world.objects[object_id].body)
    return 0 if hi[0] - lo[0] < hi[1] - lo[1] else ROTATIONS // 4


@pytest.mark.parametrize("rotation", range(ROTATIONS))
def test_rotation_puts_its_direction_along_x(rotation):
    # A bright dot one step along theta_r from the centre must land on the +x axis of the rotated map.
    image = torch.zeros(1, GRID, GRID)
    theta = angle(rotation)
    row, col = round(GRID / 2 + 20 * np.sin(theta) - 0.5), round(GRID / 2 + 20 * np.cos(theta) - 0.5)
    image[0, row - 1:row + 2, col - 1:col + 2] = 1.0
    rotated = rotate(image, [rotation])[0, 0]
    size = rotated.shape[-1]
    peak_row, peak_col = np.unravel_index(int(torch.argmax(rotated)), rotated.shape)
    assert abs(peak_row - (size / 2 - 0.5)) <= 1.5 and abs(peak_col - (size / 2 - 0.5 + 20)) <= 1.5
    back = unrotate(rotate(image, [rotation]), [rotation], GRID, GRID)[0, 0]
    assert np.unravel_index(int(torch.argmax(back)), back.shape) == pytest.approx((row, col), abs=1)


@pytest.mark.parametrize("rotation", [0, 3, 4, 9, 15])
def test_decoded_commands_point_the_way_the_rotation_says(rotation):
    observation = observe_flat()
    theta = angle(rotation)
    grasp = decode(PixelAction("grasp", rotation, 40, 10), observation)
    push = decode(PixelAction("push", rotation, 40, 10), observation)
    assert isinstance(grasp, GraspCommand) and isinstance(push, PushCommand)
    assert grasp.pose[:3, 0] == pytest.approx([np.cos(theta), np.sin(theta), 0.0])  # closing axis
    assert grasp.pose[:3, 2] == pytest.approx([0.0, 0.0, -1.0])  # straight down
    assert np.linalg.det(grasp.pose[:3, :3]) == pytest.approx(1.0)
    assert push.direction == pytest.approx([np.cos(theta), np.sin(theta), 0.0]) and push.length == PUSH_LENGTH
    x, y = cell_position(40, 10)
    assert grasp.pose[:2, 3] == pytest.approx([x, y]) and push.start[:2] == pytest.approx([x, y])


def observe_flat():
    """A heightmap of an empty table (no simulation needed)."""
    from agents.pixelwise.observation import CHANNELS, PixelObservation

    zeros = np.zeros((GRID, GRID), dtype=np.float32)
    return PixelObservation(np.zeros((len(CHANNELS), GRID, GRID), np.float32), zeros, zeros.astype(np.int32),
                            zeros.astype(bool), np.ones((GRID, GRID), bool))


def test_removing_a_cell_without_an_object_is_infeasible():
    command = decode(PixelAction("remove", 0, 5, 5), observe_flat())
    assert isinstance(command, InfeasibleCommand) and command.reason == "no_object_at_pixel"
    with pytest.raises(ValueError, match="outside"):
        decode(PixelAction("grasp", 0, GRID, 0), observe_flat())
    with pytest.raises(ValueError, match="rotation"):
        PixelAction("grasp", ROTATIONS, 0, 0)


def test_heightmap_sees_a_box_where_it_is(world, catalogue):
    box = place(world, catalogue, "pudding_box", position=(0.1, -0.05, 0.05))
    observation = observe(world.observe())
    rows, cols = np.nonzero(observation.instance == box)
    x, y = cell_position(int(rows.mean()), int(cols.mean()))
    assert (x, y) == pytest.approx(tuple(world.object_pose(box)[:2, 3]), abs=0.015)
    assert observation.target[observation.instance == box].all() and not observation.target[observation.instance == 0].any()
    top = world.object_pose(box)[2, 3] * 2
    assert observation.height[_cell(0.1, -0.05)] == pytest.approx(top, abs=0.01)


def test_grasp_at_a_box_cell_lands_on_the_box(world, catalogue):
    box = place(world, catalogue, "gelatin_box", position=(-0.05, 0.08, 0.05))
    observation = observe(world.observe())
    row, col = _cell(*world.object_pose(box)[:2, 3])
    assert observation.instance[row, col] == box
    command = decode(PixelAction("grasp", _short_side_rotation(world, box), row, col), observation)
    result = execute(world, command)
    assert result.lifted == box and result.reason == "target_lifted"
    # The same cell as a removal names the box, and a grasp beside it lifts nothing.
    assert decode(PixelAction("remove", 0, row, col), observation).object_id == box


def test_remove_at_a_box_cell_takes_that_box(world, catalogue):
    target = place(world, catalogue, "apple", position=(0.15, 0.12, 0.05))
    box = place(world, catalogue, "pudding_box", position=(-0.08, -0.04, 0.05), target=False)
    world.target_id = target
    observation = observe(world.observe())
    row, col = _cell(*world.object_pose(box)[:2, 3])
    command = decode(PixelAction("remove", _short_side_rotation(world, box), row, col), observation)
    assert isinstance(command, RemoveCommand) and command.object_id == box
    result = execute(world, command)
    assert result.removed == (box,) and target in world.objects


@pytest.mark.parametrize("rotation, sign", [(0, 1.0), (ROTATIONS // 2, -1.0)])
def test_push_moves_the_box_it_starts_beside_along_its_angle(world, catalogue, rotation, sign):
    box = place(world, catalogue, "sugar_box")
    other = place(world, catalogue, "tomato_soup_can", position=(0.0, 0.18, 0.05), target=False)
    before = {i: world.object_pose(i)[:3, 3].copy() for i in (box, other)}
    lo, hi = world.sim.client.getAABB(world.objects[box].body)
    start_x = (lo[0] - 0.03) if sign > 0 else (hi[0] + 0.03)  # 3 cm outside the box, on the side it is pushed from
    row, col = _cell(start_x, before[box][1])
    result = execute(world, decode(PixelAction("push", rotation, row, col), observe(world.observe())))
    moved = world.object_pose(box)[:3, 3] - before[box]
    assert result.succeeded and box in result.displaced
    assert sign * moved[0] > 0.02 and abs(moved[1]) < 0.03
    assert np.linalg.norm(world.object_pose(other)[:3, 3] - before[other]) < 0.01  # the can 18 cm away stays put
