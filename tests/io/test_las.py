import io as pyio
from pathlib import Path

import laspy
import numpy as np
import pytest
from laspy.vlrs.vlrlist import VLRList

from lidarinspect import io
from lidarinspect.core import PointCloud, ReadError, WriteError

PEER = Path(__file__).resolve().parents[3] / "shared" / "data" / "peer-las"


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_round_trip_labels_fields_offsets(tmp_path, cloud, ext):
    path = tmp_path / f"s.{ext}"
    io.write(cloud, path)
    back = io.read(path)
    assert len(back) == len(cloud)
    assert np.abs(back.points - cloud.points).max() <= 0.0005 + 1e-9  # 1 mm scale → ≤ 0.5 mm
    assert np.array_equal(back.fields["label"], cloud.fields["label"])
    assert np.array_equal(back.fields["element_id"], cloud.fields["element_id"])
    assert np.allclose(back.fields["deviation"], cloud.fields["deviation"])
    assert np.array_equal(back.fields["intensity"], cloud.fields["intensity"])
    assert np.array_equal(back.fields["rgb"] // 257, cloud.fields["rgb"])
    assert back.schema is not None and back.schema.name == "catenary"
    # classification carries the documented ASPRS mapping of the labels
    assert np.array_equal(back.fields["classification"], cloud.schema.to_asprs(cloud.fields["label"]))
    raw = laspy.read(path)
    assert raw.header.point_format.id >= 6 and "label" in raw.point_format.extra_dimension_names


def test_scale_offset_and_format_preserved_from_source(tmp_path):
    src = PEER / "simple.las"
    cloud = io.read(src)
    io.write(cloud, tmp_path / "out.las")
    a, b = laspy.read(src), laspy.read(tmp_path / "out.las")
    assert b.header.point_format.id == a.header.point_format.id == 3
    assert np.allclose(b.header.scales, a.header.scales)
    assert np.array_equal(a.X, b.X) and np.array_equal(a.Z, b.Z)
    assert np.array_equal(a.classification, b.classification)
    assert np.array_equal(a.intensity, b.intensity) and np.array_equal(a.red, b.red)
    assert np.array_equal(a.gps_time, b.gps_time)


def test_format_promoted_for_user_codes(tmp_path):
    cloud = io.read(PEER / "simple.las")
    labelled = cloud.with_fields(label=np.ones(len(cloud), np.uint8)).with_schema("catenary")
    io.write(labelled, tmp_path / "out.las")
    raw = laspy.read(tmp_path / "out.las")
    assert raw.header.point_format.id == 7  # 3 → 7: code 64 needs 8-bit classes
    assert set(np.unique(raw.classification)) == {64}


def test_float_intensity_and_wide_fields_are_lossless(tmp_path):
    n = 50
    c = PointCloud(np.random.rand(n, 3), fields={"intensity": np.random.rand(n), "normal": np.random.rand(n, 3), "flag": np.arange(n) % 2 == 0})
    io.write(c, tmp_path / "f.las")
    back = io.read(tmp_path / "f.las")
    assert np.allclose(back.fields["intensity"], c.fields["intensity"], atol=1e-7)
    assert back.fields["normal"].shape == (n, 3) and np.allclose(back.fields["normal"], c.fields["normal"])
    assert back.fields["flag"].dtype == bool and np.array_equal(back.fields["flag"], c.fields["flag"])


def test_crs_round_trip(tmp_path, cloud):
    wkt = 'PROJCS["ETRS89 / UTM zone 32N",GEOGCS["ETRS89"]]'
    io.write(PointCloud(cloud.xyz, cloud.offset, fields=cloud.fields, crs_wkt=wkt), tmp_path / "c.laz")
    assert io.read(tmp_path / "c.laz").crs_wkt == wkt


def test_streams(cloud):
    buf = pyio.BytesIO()
    io.write(cloud, buf, format="laz")
    buf.seek(0)
    back = io.read(buf, format="laz")
    assert np.array_equal(back.fields["label"], cloud.fields["label"])
    buf.seek(0)
    assert len(io.read(buf)) == len(cloud)  # detected from the magic bytes


def test_chunks_match_whole(tmp_path, cloud):
    io.write(cloud, tmp_path / "s.laz")
    chunks = list(io.read_chunks(tmp_path / "s.laz", chunk_size=300))
    assert [len(c) for c in chunks] == [300] * 6 + [200]
    assert all(np.array_equal(c.offset, chunks[0].offset) for c in chunks)
    whole = PointCloud.concat(chunks)
    assert np.array_equal(whole.fields["label"], cloud.fields["label"])
    assert np.abs(whole.points - cloud.points).max() <= 0.0005 + 1e-9


def test_asprs_schema_fills_labels_from_classification(tmp_path):
    c = PointCloud(np.random.rand(4, 3), fields={"classification": np.array([15, 16, 64, 2], np.uint8)})
    io.write(c, tmp_path / "a.las")
    back = io.read(tmp_path / "a.las", asprs_schema="catenary")
    assert back.fields["label"].tolist() == [5, 7, 1, 255]


def test_empty_cloud(tmp_path):
    io.write(PointCloud(np.empty((0, 3))), tmp_path / "e.las")
    assert len(io.read(tmp_path / "e.las")) == 0


def test_bad_inputs(tmp_path, cloud):
    (tmp_path / "empty.las").write_bytes(b"")
    with pytest.raises(ReadError, match="LASF"):
        io.read(tmp_path / "empty.las")
    (tmp_path / "magic.las").write_bytes(b"ply\nformat ascii 1.0\n")
    with pytest.raises(ReadError, match="magic"):
        io.read(tmp_path / "magic.las")
    io.write(cloud, tmp_path / "ok.las")
    data = (tmp_path / "ok.las").read_bytes()
    (tmp_path / "trunc.las").write_bytes(data[: len(data) // 2])
    with pytest.raises(ReadError, match="truncated"):
        io.read(tmp_path / "trunc.las")
    io.write(cloud, tmp_path / "ok.laz")
    data = (tmp_path / "ok.laz").read_bytes()
    (tmp_path / "trunc.laz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ReadError):
        io.read(tmp_path / "trunc.laz")
    (tmp_path / "hdr.las").write_bytes(data[:100])
    with pytest.raises(ReadError):
        io.read(tmp_path / "hdr.las")


def test_corrupt_header_sizes_are_refused_not_walked(tmp_path, cloud):
    """A garbage VLR count or point offset made laspy read past the end for ever; now a ReadError."""
    (tmp_path / "noise.las").write_bytes(b"LASF" + bytes(range(256)) * 3)
    with pytest.raises(ReadError, match="corrupt"):
        io.read(tmp_path / "noise.las")
    io.write(cloud, tmp_path / "ok.las")
    data = bytearray((tmp_path / "ok.las").read_bytes())
    data[100:104] = (10**6).to_bytes(4, "little")  # a million VLRs before the points
    (tmp_path / "vlrs.las").write_bytes(bytes(data))
    with pytest.raises(ReadError, match="VLRs"):
        io.read(tmp_path / "vlrs.las")
    with pytest.raises(ReadError, match="VLRs"):
        io.read(pyio.BytesIO(bytes(data)))


def _las14_with_evlr(path: Path) -> bytearray:
    header = laspy.LasHeader(point_format=6, version="1.4")
    las = laspy.LasData(header)
    las.x, las.y, las.z = np.arange(5.0), np.zeros(5), np.ones(5)
    las.evlrs = VLRList([laspy.VLR("lidarinspect", 7, "a test EVLR", b"x" * 100)])
    las.write(path)
    return bytearray(path.read_bytes())


def test_corrupt_extended_vlrs_are_refused_not_walked(tmp_path):
    """A garbage EVLR count or length made laspy build EVLRs for minutes, past 18 GB (a fuzz case)."""
    data = _las14_with_evlr(tmp_path / "ok.las")
    assert data[25] == 4 and int.from_bytes(data[243:247], "little") == 1
    assert len(io.read(tmp_path / "ok.las")) == 5
    many = bytearray(data)
    many[243:247] = (2**31).to_bytes(4, "little")
    (tmp_path / "many.las").write_bytes(bytes(many))
    with pytest.raises(ReadError, match="extended VLRs .* cannot fit") as exc:
        io.read(tmp_path / "many.las")
    assert "many.las" in str(exc.value)
    start = int.from_bytes(data[235:243], "little")
    long = bytearray(data)
    long[start + 20:start + 28] = (2**40).to_bytes(8, "little")  # its record length: a terabyte
    (tmp_path / "long.las").write_bytes(bytes(long))
    with pytest.raises(ReadError, match="extended VLR 1 of 1 ends at byte"):
        io.read(tmp_path / "long.las")
    with pytest.raises(ReadError, match="extended VLR 1 of 1"):
        io.read(pyio.BytesIO(bytes(long)))


def test_failed_write_leaves_nothing(tmp_path):
    far = PointCloud(np.array([[0.0, 0, 0], [5e6, 0, 0]]))  # 5,000 km at 1 mm does not fit int32
    with pytest.raises(WriteError, match="larger scale"):
        io.write(far, tmp_path / "far.las")
    assert list(tmp_path.iterdir()) == []
    io.write(far, tmp_path / "far.las", scale=0.01)
    assert io.read(tmp_path / "far.las").points[1, 0] == pytest.approx(5e6)


def test_nan_coordinates(tmp_path):
    c = PointCloud(np.array([[0.0, 0, 0], [np.nan, 0, 0]]))
    with pytest.raises(WriteError, match="NaN"):
        io.write(c, tmp_path / "nan.las")
    assert list(tmp_path.iterdir()) == []


def test_survey_far_from_header_offset(tmp_path, make_survey_cloud):
    c = make_survey_cloud(100)
    io.write(c, tmp_path / "a.las")
    raw = laspy.read(tmp_path / "a.las")
    raw.header.offsets = [0.0, 0.0, 0.0]  # rewrite with zero offset, like many real files
    raw.header.scales = [0.001, 0.001, 0.001]
    raw.x, raw.y, raw.z = c.points[:, 0], c.points[:, 1], c.points[:, 2]
    raw.write(tmp_path / "b.las")
    back = io.read(tmp_path / "b.las")
    assert np.abs(back.xyz).max() < 1e4  # re-centred: float32 of the local part stays precise
    assert np.abs(back.points - c.points).max() <= 0.0005 + 1e-9
