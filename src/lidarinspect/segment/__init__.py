"""Label surveys of any size with a trained network (the shipped models by default).

>>> from lidarinspect.segment import Segmenter, segment_file
>>> summary = segment_file("survey.laz", "labelled.laz", seg=Segmenter(scene="catenary"))  # doctest: +SKIP

Imports ``core``, ``io``, ``preprocess``, ``models`` and ``deploy``.
"""

from ._plan import SamplingPlan
from .engine import SCENES, Prediction, Segmenter, guess_scene
from .files import label_stream, segment_file, summary_of

__all__ = ["SCENES", "Prediction", "SamplingPlan", "Segmenter", "guess_scene", "label_stream", "segment_file", "summary_of"]
