"""Reference clouds: area-uniform sampling, the simulator's design.glb, labelled clouds, saving."""

import json

import numpy as np
import pytest

from lidarinspect import io
from lidarinspect.core.errors import MissingField, ParameterError, ReadError
from lidarinspect.core.mesh import LabelledMesh
from lidarinspect.core.pointcloud import PointCloud
from lidarinspect.progress import (
    DesignModel,
    load_reference,
    reference_from_design,
    sample_mesh,
    save_reference,
)
from lidarinspect.sim._building_parts import boxes_mesh
from lidarinspect.sim.building import generate_building
from lidarinspect.sim.building_survey import write_design_glb


def test_sampling_is_area_uniform_with_the_faces_class_element_and_normal():
    mesh = LabelledMesh.merge([boxes_mesh(np.array([[[0, 0, 0], [4, 0.2, 3]]]), 2, 7, "wall"),
                               boxes_mesh(np.array([[[0, 1, 0], [1, 2, 0.5]]]), 8, 9, "chair")])
    cloud = sample_mesh(mesh, spacing=0.02, seed=1)
    area_wall = 2 * (4 * 0.2 + 4 * 3 + 0.2 * 3)
    n_wall = int((cloud.fields["element_id"] == 7).sum())
    assert n_wall == pytest.approx(area_wall / 0.02**2, rel=0.01)
    assert set(np.unique(cloud.label[cloud.fields["element_id"] == 9])) == {8}
    top = cloud.points[:, 2] > 3 - 1e-9
    assert np.allclose(cloud.fields["normal"][top], [0, 0, 1], atol=1e-6)
    with pytest.raises(ParameterError):
        sample_mesh(mesh, spacing=0)


def test_an_inside_out_element_gets_outward_normals_an_open_plane_keeps_its_own():
    box = boxes_mesh(np.array([[[0, 0, 0], [4, 0.2, 3]]]), 2, 7, "wall")
    flipped = LabelledMesh(box.vertices, box.faces[:, ::-1], box.label, box.element)  # wound inside out
    plane = LabelledMesh(np.array([[0, 0, 5.0], [1, 0, 5], [1, 1, 5], [0, 1, 5]]), np.array([[0, 2, 1], [0, 3, 2]]),
                         np.full(2, 0, np.uint8), np.full(2, 3, np.int32))  # a ceiling drawn facing down
    for mesh in (box, flipped):
        cloud = sample_mesh(LabelledMesh.merge([mesh, plane]), spacing=0.05)
        wall = cloud.fields["element_id"] == 7
        centre = cloud.points[wall].mean(0)
        out = np.einsum("ij,ij->i", cloud.points[wall] - centre, cloud.fields["normal"][wall])
        assert (out > 0).all()
        assert np.allclose(cloud.fields["normal"][~wall], [0, 0, -1])


def test_the_simulators_design_glb_becomes_a_labelled_reference_with_its_element_ids(tmp_path):
    design = generate_building(11, 2)
    write_design_glb(design, tmp_path / "design.glb")
    ref = load_reference(tmp_path / "design.glb", spacing=0.05)
    assert len(ref.elements) == len(design.elements) and not ref.unmapped
    for e in design.elements:
        row = ref.elements[e.id]
        assert f"#{e.id} " in row["name"] and row["class"] == e.label
        pts = ref.cloud.points[ref.cloud.fields["element_id"] == e.id]
        lo, hi = e.bbox
        assert np.all(pts >= lo - 1e-6) and np.all(pts <= hi + 1e-6)
    assert ref.elements[0]["area"] == pytest.approx(design.elements[0].area, rel=1e-6)


def test_a_labelled_cloud_is_a_reference_elements_from_ids_or_components(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.uniform([0, 0, 0], [1, 1, 0.01], (500, 3))
    b = rng.uniform([3, 0, 0], [4, 1, 0.01], (500, 3))  # same class, another piece
    c = rng.uniform([0, 3, 0], [1, 4, 1], (500, 3))
    pts = np.vstack([a, b, c])
    label = np.repeat(np.array([1, 1, 8], np.uint8), 500)
    np.save(tmp_path / "ref.npy", np.column_stack([pts, label]))
    io.write(PointCloud(pts, fields={"label": label}, schema="s3dis"), tmp_path / "ref.ply")
    ref = load_reference(tmp_path / "ref.ply")
    assert len(ref.elements) == 3
    assert sorted(e["class_name"] for e in ref.elements.values()) == ["chair", "floor", "floor"]
    eid = np.repeat(np.array([5, 5, 6], np.int32), 500)
    io.write(PointCloud(pts, fields={"label": label, "element_id": eid}, schema="s3dis"), tmp_path / "ids.las")
    ref = load_reference(tmp_path / "ids.las")
    assert sorted(ref.elements) == [5, 6] and ref.elements[5]["points"] == 1000
    io.write(PointCloud(pts), tmp_path / "nolabels.ply")
    with pytest.raises(MissingField, match="labels"):
        load_reference(tmp_path / "nolabels.ply")
    with pytest.raises(ReadError):
        load_reference(tmp_path / "absent.ifc")


def test_save_reference_writes_npy_and_the_elements_table(tmp_path):
    mesh = boxes_mesh(np.array([[[0, 0, 0], [2, 0.2, 2.5]]]), 2, 0, "wall")
    ref = reference_from_design(DesignModel(mesh, [{"id": 0, "class": 2, "name": "wall A"}], "test"), 0.05)
    save_reference(ref, tmp_path / "ref.npy")
    table = json.loads((tmp_path / "ref.elements.json").read_text())
    assert table["elements"][0]["name"] == "wall A" and table["spacing"] == 0.05
    back = load_reference(tmp_path / "ref.npy")
    assert len(back.cloud) == len(ref.cloud) and back.elements[0]["name"] == "wall A"
    assert np.array_equal(back.cloud.label, ref.cloud.label)
