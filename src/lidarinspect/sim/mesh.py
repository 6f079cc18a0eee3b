"""Labelled triangle meshes (re-exported from :mod:`lidarinspect.core.mesh`, where they live)."""

from ..core.mesh import LabelledMesh

__all__ = ["LabelledMesh"]
