"""Keep in a checkpoint the held-out figures of the labels `evaluate` gives by default.

    python scripts/record_default_score.py CHECKPOINT_OR_NAME DATA

Scores the checkpoint on DATA's test split as ``lidarinspect evaluate`` does by default, without a
context stage (for a building model: overlapping blocks, ``--block-stride auto``), and writes the
figures into its contract as ``metrics.test_default``, which ``lidarinspect models --pretrained`` lists
(marked ``*``). A pretrained name rewrites the shipped file; the card is left as it is.
``scripts/ship_pretrained.py`` does the same for every model it ships.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lidarinspect.cli.evaluate_cmd import record_default
from lidarinspect.models.pretrained import resolve_checkpoint


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="a .safetensors checkpoint or a pretrained name")
    ap.add_argument("data", type=Path, help="dataset folder whose 'test' split holds the held-out scenes")
    args = ap.parse_args()
    path = resolve_checkpoint(args.checkpoint).path
    figures = record_default(path, args.data)
    how = f"blocks {figures['block_stride']:.3f} m apart" if "block_stride" in figures else (
        "dropper refinement" if figures["refine"] else "the network alone")
    print(f"{path}: test mIoU {100 * figures['miou']:.2f} %, mean precision {100 * figures['mean_precision']:.2f} %, "
          f"MA {100 * figures['mean_accuracy']:.2f} %, OA {100 * figures['overall_accuracy']:.2f} % "
          f"({figures['points']:,} points; {how}); kept as metrics.test_default")
    print("IoU: " + ", ".join(f"{k} {100 * v:.2f}" for k, v in figures["iou"].items() if v is not None))


if __name__ == "__main__":
    main()
