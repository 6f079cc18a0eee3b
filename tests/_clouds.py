"""Sample clouds shared by the tests (importable: pytest puts tests/ on sys.path)."""

import numpy as np

from lidarinspect.core import PointCloud


def survey_cloud(n=2000, offset=(1_000_000.0, 2_000_000.0, 100.0), seed=0, schema="catenary"):
    """A labelled cloud at survey coordinates with the usual fields and an extra float field."""
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3)) * [50.0, 20.0, 8.0] + np.asarray(offset)
    return PointCloud.from_absolute(
        pts,
        fields={
            "label": np.where(rng.random(n) < 0.05, 255, rng.integers(0, 8, n)),
            "intensity": rng.integers(0, 4000, n).astype(np.float32),
            "rgb": rng.integers(0, 256, (n, 3)).astype(np.uint8),
            "element_id": rng.integers(0, 500, n),
            "deviation": rng.normal(size=n).astype(np.float32),
        },
        schema=schema,
    )


OFFSET = np.array([1.0e6, 2.0e6, 0.0])


def rich_cloud(n=300, seed=0, **extra):
    """A cloud at 10^6 m with labels, intensity, rgb, an extra float, element ids and (n, 3) normals.

    ``extra`` maps field names to ``fn(rng, n) -> array`` for format-specific fields.
    """
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 50, (n, 3)) + OFFSET + [0, 0, 300.0]
    fields = {
        "label": rng.integers(0, 13, n).astype(np.uint8),
        "intensity": rng.random(n).astype(np.float32),
        "rgb": rng.integers(0, 256, (n, 3)).astype(np.uint8),
        "deviation": rng.normal(size=n).astype(np.float32),
        "element_id": rng.integers(0, 40, n).astype(np.int32),
        "normal": rng.normal(size=(n, 3)),
    }
    fields.update({k: fn(rng, n) for k, fn in extra.items()})
    return PointCloud.from_absolute(pts, offset=OFFSET, fields=fields)




def assert_same_cloud(back, cloud, schema="s3dis"):
    """``back`` equals ``cloud`` exactly: count, points (<= 1 mm), offset, schema, every field's dtype and values."""
    assert len(back) == len(cloud)
    assert np.abs(back.points - cloud.points).max() <= 1e-3
    assert np.array_equal(back.offset, cloud.offset)
    assert back.schema is not None and back.schema.name == schema
    assert set(back.fields) == set(cloud.fields)
    for key, want in cloud.fields.items():
        assert back.fields[key].dtype == want.dtype, key
        assert back.fields[key].shape == want.shape, key
        assert np.array_equal(back.fields[key], want), key


def s3dis_tree(root, areas=(1, 5), side=2.0, per_class=300, seed=0):
    """A fake S3DIS tree under ``root/s3dis``: one office per ``Area_N`` holding a floor, a ceiling and a
    chair layer of ``per_class`` points each (x y z r g b Annotations files). Returns the tree's root."""
    rng = np.random.default_rng(seed)
    for area in areas:
        ann = root / "s3dis" / f"Area_{area}" / "office_1" / "Annotations"
        ann.mkdir(parents=True)
        for cls, z in [("floor", 0.0), ("ceiling", 2.5), ("chair", 0.5)]:
            pts = np.column_stack([rng.uniform(0, side, per_class), rng.uniform(0, side, per_class),
                                   np.full(per_class, z) + rng.normal(0, 0.02, per_class),
                                   rng.integers(0, 256, (per_class, 3))])
            np.savetxt(ann / f"{cls}_1.txt", pts, fmt="%.4f %.4f %.4f %d %d %d")
    return root / "s3dis"
