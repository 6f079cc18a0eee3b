"""Segmentation networks, their registry and checkpoints; imports only ``core`` of lidarinspect (and torch)."""

from .checkpoint import Checkpoint, load_checkpoint, read_contract, save_checkpoint
from .registry import ModelInfo, create_model, list_models, model_info, register_model

__all__ = ["Checkpoint", "ModelInfo", "create_model", "list_models", "load_checkpoint", "model_info",
           "read_contract", "register_model", "save_checkpoint"]
