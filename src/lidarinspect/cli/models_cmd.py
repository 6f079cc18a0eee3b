"""`lidarinspect models`: the registered segmentation networks, their size and cost.

torch is imported only when the command runs, so the CLI starts fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from ..core.errors import ParameterError

__all__ = ["models", "listed_figures"]


def listed_figures(checkpoint: Path) -> tuple[dict[str, Any], bool]:
    """The held-out figures ``models --pretrained`` lists for a checkpoint, and whether they are those of
    the labels ``segment`` gives by default: its context stage's when it has one fitted to these weights
    (they include the stage), else its own ``metrics.test_default`` (``evaluate_cmd.record_default``),
    else the network alone's ``metrics.test``."""
    from ..models.checkpoint import read_contract, read_weights_digest
    from ..models.context import context_path, read_context_contract

    metrics = read_contract(checkpoint).get("metrics") or {}
    stage = context_path(checkpoint)
    if stage.is_file():
        staged = read_context_contract(stage)
        if "miou" in (staged.get("test") or {}) and staged.get("base_sha256") == read_weights_digest(checkpoint):
            return staged["test"], True
    if "miou" in (metrics.get("test_default") or {}):
        return metrics["test_default"], True
    return metrics.get("test") or {}, False


def _pretrained_table(console: Any) -> None:
    from rich.table import Table

    from ..models.pretrained import list_pretrained

    table = Table(title="pretrained checkpoints shipped in the package (`--card NAME` prints a model card)",
                  caption="test mIoU: on held-out scenes; * of the labels `segment` and `evaluate` give by "
                          "default (with the model's context stage and dropper refinement, or overlapping blocks), "
                          "else of the network alone")
    for col in ("name", "model", "classes", "features", "points", "test mIoU", "size", "task"):
        table.add_column(col, justify="right" if col in ("points", "test mIoU", "size") else "left",
                         no_wrap=col in ("name", "test mIoU"))
    for info in list_pretrained():
        if not info.path.is_file():
            table.add_row(info.name, "[red]missing from this installation[/red]", "", "", "", "", "", info.task)
            continue
        c = info.contract()
        test, default = listed_figures(info.path)
        mark = " *" if default else ""
        miou = f"{100 * test['miou']:.2f} %{mark}" if isinstance(test.get("miou"), (int, float)) else "-"
        table.add_row(info.name, c["model"]["name"], f"{c['schema']['name']} ({len(c['schema']['classes'])})",
                      ", ".join(c["features"]), str(c["points_per_sample"]), miou,
                      f"{info.path.stat().st_size / 1024:.0f} KiB", info.task)
    console.print(table)


def models(
    points: Annotated[int, typer.Option(help="Input points per cloud at which to count the MACs (batch 1).")] = 300,
    pretrained: Annotated[bool, typer.Option("--pretrained", help="List the shipped pretrained checkpoints instead.")] = False,
    card: Annotated[str | None, typer.Option("--card", help="Print the model card of a pretrained checkpoint.")] = None,
) -> None:
    """List the registered networks: description, parameters, MACs at --points, reference."""
    from rich.console import Console
    from rich.table import Table

    console = Console(highlight=False)
    if card is not None:
        from ..models.pretrained import model_card

        print(model_card(card), end="")
        return
    if pretrained:
        _pretrained_table(console)
        return
    if points < 1:
        raise ParameterError(f"--points must be >= 1, got {points}")
    from ..models.complexity import complexity_table, human_count

    table = Table(title=f"models (8 classes, xyz input; MACs of one forward at 1 x {points} points)")
    table.add_column("name", no_wrap=True)
    table.add_column("description")
    table.add_column("parameters", justify="right", no_wrap=True)
    table.add_column(f"MACs @ {points} pts", justify="right", no_wrap=True)
    table.add_column("reference")
    for row in complexity_table(points=points):
        table.add_row(row.name, row.description, f"{row.parameters:,}", human_count(row.macs), row.reference)
    console.print(table)
