"""Training and evaluation of the segmentation networks.

>>> from lidarinspect.train import TrainConfig, fit, load_checkpoint
>>> result = fit(TrainConfig(data="sim_out/", model="robotnet", epochs=20))      # doctest: +SKIP
>>> ckpt = load_checkpoint(result.best, expect_schema="catenary", expect_features=["xyz"])  # doctest: +SKIP
>>> net = ckpt.build_model()                                                      # doctest: +SKIP

* :mod:`.config` — :class:`TrainConfig` (typed; TOML / JSON / flags) and :func:`load_config`;
* :mod:`.loop` — :func:`fit`, the loop with validation mIoU, early stopping and exact resume;
* :mod:`.checkpoint` — safetensors checkpoints carrying their contract (model, schema,
  features, normalisation, data, metrics, versions) and :func:`load_checkpoint`;
* :mod:`.metrics` / :mod:`.evaluate` — confusion matrix, IoU, scoring a model on a dataset.

Imports data, models, core and io of lidarinspect (not sim, not cli).
"""

from ..core.metrics import ConfusionMatrix
from ..models.checkpoint import (
    Checkpoint,
    load_checkpoint,
    load_state,
    read_contract,
    save_checkpoint,
)
from ._log import COLUMNS as LOG_COLUMNS
from ._log import read_log
from .config import TrainConfig, load_config
from .loop import TrainResult, fit, resolve_config

__all__ = [
    "TrainConfig",
    "load_config",
    "fit",
    "resolve_config",
    "TrainResult",
    "Checkpoint",
    "load_checkpoint",
    "save_checkpoint",
    "read_contract",
    "load_state",
    "read_log",
    "LOG_COLUMNS",
    "ConfusionMatrix",
]
