"""CPU seconds per episode of one agent, in one process: the figure to compare two commits by on a busy machine.

Usage: python scripts/episode_cpu.py AGENT OBJECTS SCENES [--warm] [--option NAME=VALUE ...]
Plays scenes 0..SCENES-1 of validation suite 1 after one unmeasured warm-up episode (imports,
networks); `--warm` plays them once more first, so a scene cache serves them. It uses only what
every commit since the evaluation runner has (`agents.runners.evaluation._Runner`), so it runs on an
old checkout too: `PYTHONPATH=OLD python scripts/episode_cpu.py ...`. The scene cache is a fresh
temporary folder, never the user's.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def option(text: str) -> tuple[str, object]:
    name, _, value = text.partition("=")
    if not name or not value:
        raise argparse.ArgumentTypeError(f"options are NAME=VALUE, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        return name, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("agent")
    parser.add_argument("objects", type=int)
    parser.add_argument("scenes", type=int)
    parser.add_argument("--warm", action="store_true")
    parser.add_argument("--option", type=option, action="append", default=[])
    args = parser.parse_args()
    os.environ["XPGRL_SCENE_CACHE"] = tempfile.mkdtemp(prefix="xpgrl-episode-cpu-")
    import torch

    torch.set_num_threads(1)
    from agents.runners.evaluation import _Runner, _Setup

    runner = _Runner(_Setup(args.agent, dict(args.option), 1))
    runner.run(args.objects, args.scenes)
    for scene in range(args.scenes if args.warm else 0):
        runner.run(args.objects, scene)
    start, motions = time.process_time(), 0
    for scene in range(args.scenes):
        motions += len(runner.run(args.objects, scene)[1])
    cpu = time.process_time() - start
    runner.close()
    print(f"{args.agent} {dict(args.option)} {args.objects} objects, {'warm' if args.warm else 'cold'}: "
          f"{cpu / args.scenes:.2f} CPU s per episode, {motions / args.scenes:.1f} motions, "
          f"{cpu / max(motions, 1):.2f} CPU s per motion")


if __name__ == "__main__":
    main()
