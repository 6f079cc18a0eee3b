"""Pretrained checkpoints shipped inside the package, each with a model card.

The files lie in ``lidarinspect/models/pretrained/``: ``NAME.safetensors`` (a checkpoint with its
contract, see :mod:`lidarinspect.models.checkpoint`) and ``NAME.md`` (the model card: data and
seeds, budget, held-out metrics). ``scripts/train_default_models.sh`` reproduces them.

>>> [p.name for p in list_pretrained()]                      # doctest: +SKIP
['robotnet-catenary', 'robotnet-building', 'robotnet-catenary-intensity']
>>> model = load_pretrained("robotnet-catenary").build_model()  # doctest: +SKIP
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.errors import ParameterError, ReadError
from .checkpoint import Checkpoint, load_checkpoint, read_contract

__all__ = ["PRETRAINED_DIR", "PretrainedInfo", "list_pretrained", "pretrained_info", "load_pretrained",
           "default_pretrained", "model_card", "resolve_checkpoint"]

PRETRAINED_DIR = Path(__file__).parent / "pretrained"


@dataclass(frozen=True)
class PretrainedInfo:
    """One shipped checkpoint: ``name`` (what users type), its task, the schema it labels and whether
    it is that schema's default (``model='auto'``); a non-default one is picked by name."""

    name: str
    task: str
    default_for: str
    default: bool = True

    @property
    def path(self) -> Path:
        return PRETRAINED_DIR / f"{self.name}.safetensors"

    @property
    def card_path(self) -> Path:
        return PRETRAINED_DIR / f"{self.name}.md"

    def contract(self) -> dict[str, Any]:
        return read_contract(self.path)


_TABLE = {
    info.name: info
    for info in (
        PretrainedInfo("robotnet-catenary", "overhead catenary components from a 2D LiDAR (seed 000)", "catenary"),
        PretrainedInfo("robotnet-building", "S3DIS classes of construction scans (seed 001)", "s3dis"),
        PretrainedInfo("robotnet-catenary-intensity", "overhead catenary components from a 2D LiDAR with its "
                       "remission (intensity); for scans that carry it", "catenary", default=False),
    )
}


def list_pretrained() -> list[PretrainedInfo]:
    """Every shipped checkpoint, in table order."""
    return list(_TABLE.values())


def pretrained_info(name: str) -> PretrainedInfo:
    """The entry for ``name``; an unknown name raises :class:`ParameterError` with the close matches."""
    if name not in _TABLE:
        close = difflib.get_close_matches(name, list(_TABLE), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ParameterError(f"no pretrained model '{name}'{hint} Shipped: {', '.join(_TABLE)} "
                             "(`lidarinspect models --pretrained`)")
    return _TABLE[name]


def load_pretrained(name: str, expect_schema: Any = None, expect_features: Any = None) -> Checkpoint:
    """The shipped checkpoint ``name``, its contract checked against the expectations (if given)."""
    info = pretrained_info(name)
    if not info.path.is_file():
        raise ReadError(f"the pretrained checkpoint '{name}' is missing from this installation; "
                        "reinstall lidarinspect or run scripts/train_default_models.sh", info.path)
    return load_checkpoint(info.path, expect_schema=expect_schema, expect_features=expect_features)


def default_pretrained(schema: str) -> str:
    """The name of the default checkpoint for class schema ``schema`` ('catenary', 's3dis')."""
    for info in _TABLE.values():
        if info.default_for == schema and info.default:
            return info.name
    raise ParameterError(f"no pretrained model for schema '{schema}'; train one with `lidarinspect train`")


def model_card(name: str) -> str:
    """The model card (Markdown) of a shipped checkpoint."""
    info = pretrained_info(name)
    if not info.card_path.is_file():
        raise ReadError(f"the model card of '{name}' is missing from this installation", info.card_path)
    return info.card_path.read_text(encoding="utf-8")


def resolve_checkpoint(spec: str | os.PathLike, expect_schema: Any = None, expect_features: Any = None) -> Checkpoint:
    """A checkpoint from a file path or a pretrained name (a path that exists wins)."""
    path = Path(spec)
    if path.is_file() or path.suffix == ".safetensors" or os.sep in str(spec):
        return load_checkpoint(path, expect_schema=expect_schema, expect_features=expect_features)
    return load_pretrained(str(spec), expect_schema=expect_schema, expect_features=expect_features)
