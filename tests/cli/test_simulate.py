"""`lidarinspect simulate`: one command per survey kind, files + manifest, refusal to clobber."""

import json

import numpy as np

from lidarinspect import io
from lidarinspect.cli import main
from lidarinspect.core.schema import CATENARY, S3DIS
from lidarinspect.io.manifest import read_manifest, split_for_seed


def test_one_km_catenary_has_every_class(tmp_path, capsys):
    out = tmp_path / "cat"
    assert main(["simulate", "catenary", "--km", "1", "--seed", "7", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "catenary-s7" in text and "insulator" in text
    cloud = io.read(out / "catenary-s7.las")
    counts = np.bincount(cloud.fields["label"][cloud.fields["label"] < 8], minlength=8)
    assert all(counts > 0), dict(zip(CATENARY.names, counts.tolist(), strict=True))
    assert cloud.points[:, 2].max() > 990  # a full kilometre along the track
    frames = io.read(out / "catenary-s7.frames.npz")
    assert len(frames) == len(cloud) and np.array_equal(frames.fields["label"], cloud.fields["label"])


def test_manifest_splits_and_no_clobber(tmp_path, capsys):
    out = tmp_path / "cat"
    args = ["simulate", "catenary", "--km", "0.1", "--seed", "3", "--scenes", "2", "-o", str(out)]
    assert main(args) == 0
    manifest = read_manifest(out)
    assert [e.id for e in manifest] == ["catenary-s3", "catenary-s4"]
    assert [e.split for e in manifest] == [split_for_seed(3), split_for_seed(4)]
    before = (out / "catenary-s3.las").read_bytes()
    capsys.readouterr()
    assert main(args) == 2  # refused before any work
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "catenary-s3.las").read_bytes() == before
    assert main(args + ["--overwrite"]) == 0
    assert len(read_manifest(out)) == 2
    assert (out / "catenary-s3.las").read_bytes() == before  # same seed, same survey



def test_label_rule_moves_labels_not_points_and_is_recorded(tmp_path, capsys):
    base = ["simulate", "catenary", "--km", "0.1", "--seed", "5", "--split", "test"]
    assert main(base + ["-o", str(tmp_path / "near")]) == 0
    assert main(base + ["--label-rule", "dominant", "-o", str(tmp_path / "dom")]) == 0
    near, dom = io.read(tmp_path / "near" / "catenary-s5.las"), io.read(tmp_path / "dom" / "catenary-s5.las")
    np.testing.assert_array_equal(near.points, dom.points)
    changed = near.fields["label"] != dom.fields["label"]
    assert 0 < changed.sum() < 0.05 * len(near)  # a few mixed-echo points, not the scan
    (entry,) = list(read_manifest(tmp_path / "dom"))
    assert entry.meta["label_rule"] == "dominant"
    params = json.loads((tmp_path / "dom" / "catenary-s5.params.json").read_text())
    assert params["meta"]["sensor"]["label_rule"] == "dominant"
    capsys.readouterr()
    assert main(base + ["--label-rule", "majority", "-o", str(tmp_path / "bad")]) == 2
    assert "label_rule must be one of nearest, dominant" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()

def test_building_writes_scan_design_and_truth(tmp_path):
    out = tmp_path / "bld"
    assert main(["simulate", "building", "--stage", "0.5", "--rooms", "2", "--seed", "3", "-o", str(out)]) == 0
    manifest = read_manifest(out)
    (entry,) = list(manifest)
    scan = io.read(manifest.path(entry, "cloud"))
    design = io.read(manifest.path(entry, "design"))
    assert manifest.path(entry, "design").name == "design.las"
    assert scan.schema is S3DIS and design.schema is S3DIS
    truth = json.loads(manifest.path(entry, "truth").read_text())
    assert truth  # every element with its built state
    # stage 0.5: doors, windows and furniture are not built yet, but they are in the design
    assert not np.isin(scan.fields["label"], [5, 6, 7, 8, 9, 10, 11]).any()
    assert np.isin(design.fields["label"], [5, 6, 7, 8, 9, 10, 11]).any()
