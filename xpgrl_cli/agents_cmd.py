"""`xpgrl agents`: the registered agent names."""

from __future__ import annotations

import typer


def agents() -> None:
    """List the registered agents: ready, needs checkpoint (not shipped; how to train one) or planned."""
    from agents.registry import AGENTS, NEEDS_CHECKPOINT, status, train_hint

    for name, entry in AGENTS.items():
        state = status(name)
        typer.echo(f"{name:<16} {state:<16} {entry.summary}")
        if state == NEEDS_CHECKPOINT:
            typer.echo(f"{'':<16} {'':<16} no checkpoint shipped: {train_hint(name)}")
