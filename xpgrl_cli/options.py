"""Option checks shared by the commands: each failure is a one-line `typer.BadParameter` (exit 2)."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

ObjectsDirOption = Annotated[Path | None, typer.Option(
    help="Your own objects instead of the built-in catalogue: a folder of .obj/.stl/.urdf files, or of one folder "
         "per object holding its model.urdf and meshes (the PyBullet YCB packs).")]


def checked_objects_dir(path: Path | None) -> Path | None:
    """`path` if its objects load (a one-line error otherwise); None stays None (the built-in catalogue)."""
    if path is None:
        return None
    from envs.objects import ObjectCatalogueError, load_objects_dir

    try:
        load_objects_dir(path)
    except ObjectCatalogueError as error:
        raise typer.BadParameter(str(error)) from None
    return path


def writable_dir(path: Path) -> Path:
    """`path` if it is (or can be made) a writable folder; nothing is left behind on failure.

    Permission bits are not enough (root passes them on /proc): a scratch folder is made and removed
    in the nearest existing folder.
    """
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise typer.BadParameter(f"{path} is not a folder (a file is in the way: {probe})")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".xpgrl-probe-", dir=probe))
    except OSError as error:
        raise typer.BadParameter(f"cannot write to {path} ({error.strerror} in {probe})") from None
    return path


def _clashes(source: Path, target: Path) -> Iterator[Path]:
    """Paths under `target` that `source`'s items cannot be moved onto (a file onto a folder or back)."""
    for item in source.iterdir():
        there = target / item.name
        if not there.exists() and not there.is_symlink():
            continue
        if item.is_dir() and there.is_dir() and not there.is_symlink():
            yield from _clashes(item, there)
        elif item.is_dir() or there.is_dir():
            yield there


def _move_into(source: Path, target: Path) -> None:
    """Move `source`'s items into `target`, replacing files and merging folders."""
    target.mkdir(parents=True, exist_ok=True)
    for item in source.iterdir():
        there = target / item.name
        if item.is_dir() and there.is_dir():
            _move_into(item, there)
        else:
            os.replace(item, there)


@contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Write into a scratch folder beside `out`; move the files into `out` only if the block succeeds.

    A failed run leaves `out` exactly as it was (nothing partial, nothing overwritten); so does one whose
    files would land on a folder of the same name (or a folder on a file), refused before anything moves.
    """
    writable_dir(out)
    existing = out
    while not existing.exists():
        existing = existing.parent
    scratch = Path(tempfile.mkdtemp(prefix=".xpgrl-", dir=existing))
    try:
        yield scratch
        if out.exists():
            clash = next(_clashes(scratch, out), None)
            if clash is not None:
                kind = "folder" if clash.is_dir() else "file"
                raise typer.BadParameter(f"{clash} is a {kind} in the way of an output of the same name; "
                                         "move it or choose another --out")
        _move_into(scratch, out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
