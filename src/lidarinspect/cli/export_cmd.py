"""`lidarinspect export --model NAME|CKPT --format onnx -o OUT.onnx`: a deployable graph with its contract."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..core.errors import ParameterError

__all__ = ["export"]

FORMATS = ("onnx",)


def export(
    model: Annotated[str, typer.Option("--model", help="A pretrained name (see `models --pretrained`) or a checkpoint.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="The file to write (OUT.onnx).")],
    format: Annotated[str, typer.Option("--format", help="Export format: onnx.")] = "onnx",
    points: Annotated[int, typer.Option(help="Points of the example input the graph is traced with (N stays dynamic).")] = 512,
) -> None:
    """Export a model for deployment; the checkpoint's contract is embedded as metadata."""
    from rich.console import Console

    if format.lower() not in FORMATS:
        raise ParameterError(f"unknown export format {format!r}; available: {', '.join(FORMATS)}")
    from ..deploy.export import export_onnx, read_onnx_contract

    dest = export_onnx(model, out, points=points)
    contract = read_onnx_contract(dest)
    Console(highlight=False).print(
        f"{dest}: ONNX ({dest.stat().st_size / 1e6:.2f} MB), model {contract['model']['name']}, "
        f"schema {contract['schema']['name']}, features {', '.join(contract['features'])}; "
        "inputs points (batch, n, channels) → logp (batch, n, classes)")
