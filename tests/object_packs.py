"""A generated object pack in the layout of the PyBullet YCB packs: one folder per object with its model.urdf."""

from __future__ import annotations

from pathlib import Path

QUAD_BOX_OBJ = "o box\n" + "".join(f"v {x} {y} {z}\n" for x in (-0.025, 0.025) for y in (-0.03, 0.03) for z in (-0.02, 0.02)) \
    + "vn 0 0 1\n" + "".join("f " + " ".join(f"{i}//1" for i in quad) + "\n"
                             for quad in ((1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)))
"""A 5 x 6 x 4 cm box written as six quads with normals, as some YCB packs write their OBJ files."""


def pack_urdf(visual: str, collision: str = "collision.obj") -> str:
    return ('<?xml version="1.0" ?><robot name="model.urdf"><link name="baseLink"><inertial><origin xyz="0 0 0"/>'
            '<mass value=".1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>'
            f'<visual><geometry><mesh filename="{visual}" scale="1 1 1"/></geometry></visual>'
            f'<collision><geometry><mesh filename="{collision}" scale="1 1 1"/></geometry></collision></link></robot>')


def write_pack(root: Path) -> Path:
    """YcbBox (visual and collision meshes), YcbNoVisual (its visual mesh missing), a folder without a URDF."""
    files = {"YcbBox": {"model.urdf": pack_urdf("textured.obj"), "collision.obj": QUAD_BOX_OBJ,
                        "textured.obj": QUAD_BOX_OBJ, "textured.mtl": "newmtl m\n"},
             "YcbNoVisual": {"model.urdf": pack_urdf("textured_simple.obj"), "collision.obj": QUAD_BOX_OBJ},
             "textures": {"readme.txt": "not an object"}}
    for folder, contents in files.items():
        (root / folder).mkdir(parents=True)
        for name, text in contents.items():
            (root / folder / name).write_text(text)
    return root
