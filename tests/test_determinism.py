"""Results are a function of the inputs alone: no hash-map or thread order leaks into them."""

from __future__ import annotations

import subprocess
import sys

import pytest

FUSE_AND_RENDER = """
import hashlib
import numpy as np
from perception.frame import REALSENSE_D435, look_at
from perception.raycast import MeshInstance, box_mesh, render
from perception.tsdf import TargetTSDF
lens = REALSENSE_D435.scaled(320, 240)
table_vertices, table_triangles = box_mesh((0.3, 0.3, 0.01))
table = MeshInstance(table_vertices - [0, 0, 0.01], table_triangles, 0, (0.5, 0.5, 0.5))
boxes = [MeshInstance(*box_mesh((0.03 + 0.01 * i, 0.02, 0.03)), i + 1, (1.0, 0.0, 0.0)) for i in range(4)]
boxes = [MeshInstance(b.vertices + [0.1 * i - 0.15, 0.05 * (i % 2), 0.03], b.triangles, b.label, b.color)
         for i, b in enumerate(boxes)]
tsdf = TargetTSDF()
for eye in ([0.4, -0.3, 0.5], [-0.3, 0.4, 0.45]):
    tsdf.integrate(render([table, *boxes], lens, look_at(np.array(eye), np.zeros(3)), target_id=2))
view = tsdf.render(look_at(np.array([0.0, 0.5, 0.4]), np.zeros(3)), lens.scaled(160, 120), 2)
digest = hashlib.sha256(tsdf.target_centroid().tobytes() + view.depth.tobytes()).hexdigest()
print(digest)
"""


@pytest.mark.slow
def test_tsdf_results_repeat_across_processes():
    digests = {subprocess.run([sys.executable, "-c", FUSE_AND_RENDER], capture_output=True, text=True,
                              timeout=120, check=True).stdout.strip() for _ in range(3)}
    assert len(digests) == 1
