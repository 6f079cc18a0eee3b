"""Design readers: mesh files, URDF / SDF scenes and IFC models become DesignModels in metres."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from lidarinspect.core.errors import ReadError
from lidarinspect.core.schema import IGNORE, S3DIS
from lidarinspect.progress._ifc_source import read_ifc_design
from lidarinspect.progress._mesh_source import read_mesh_design
from lidarinspect.progress._urdf_source import read_sdf_design, read_urdf_design


def _bounds(design, eid):
    """(2, 3) world bounds of one element's vertices."""
    faces = design.mesh.faces[design.mesh.element == eid]
    v = design.mesh.vertices[np.unique(faces)]
    return np.stack([v.min(0), v.max(0)])


def _by_name(design):
    return {e["name"]: e for e in design.elements}


# ---------------------------------------------------------------- mesh files


def test_stl_in_millimetres_is_scaled_to_metres(tmp_path):
    trimesh.creation.box((1000.0, 200.0, 3000.0)).export(tmp_path / "part.stl")
    d = read_mesh_design(tmp_path / "part.stl", units="mm")
    assert len(d.elements) == 1 and d.elements[0]["kind"] == "mesh"
    np.testing.assert_allclose(d.mesh.bounds, [[-0.5, -0.1, -1.5], [0.5, 0.1, 1.5]])
    assert d.metadata["scale"] == 0.001 and d.metadata["units"] == "mm"
    assert d.elements[0]["class"] == IGNORE and sum(d.unmapped.values()) == 1
    d2 = read_mesh_design(tmp_path / "part.stl", default_class="clutter")
    assert d2.elements[0]["class"] == S3DIS.id_of("clutter") and not d2.unmapped
    assert d2.metadata["scale"] == 1.0


def test_glb_scene_gives_one_element_per_node_with_transforms(tmp_path):
    scene = trimesh.Scene()
    wall_t = trimesh.transformations.rotation_matrix(math.pi / 2, [0, 0, 1])
    wall_t[:3, 3] = [2.0, 5.0, 1.5]
    chair_t = np.eye(4)
    chair_t[:3, 3] = [-1.0, 0.0, 0.5]
    scene.add_geometry(trimesh.creation.box((4.0, 0.2, 3.0)), node_name="Wall_1", geom_name="Wall_1",
                       transform=wall_t)
    scene.add_geometry(trimesh.creation.box((0.5, 0.5, 1.0)), node_name="Chair_2", geom_name="Chair_2",
                       transform=chair_t)
    scene.export(tmp_path / "room.glb")
    d = read_mesh_design(tmp_path / "room.glb")
    els = _by_name(d)
    assert set(els) == {"Wall_1", "Chair_2"}
    assert els["Wall_1"]["class"] == S3DIS.id_of("wall") and els["Chair_2"]["class"] == S3DIS.id_of("chair")
    np.testing.assert_allclose(_bounds(d, els["Wall_1"]["id"]), [[1.9, 3.0, 0.0], [2.1, 7.0, 3.0]], atol=1e-6)
    np.testing.assert_allclose(_bounds(d, els["Chair_2"]["id"]), [[-1.25, -0.25, 0.0], [-0.75, 0.25, 1.0]], atol=1e-6)
    assert sorted(np.unique(d.mesh.element).tolist()) == [0, 1] and not d.unmapped


def test_bad_mesh_files_raise_read_error(tmp_path):
    (tmp_path / "junk.stl").write_bytes(b"this is not an stl file at all")
    with pytest.raises(ReadError, match="junk.stl"):
        read_mesh_design(tmp_path / "junk.stl")
    with pytest.raises(ReadError, match="nope.obj"):
        read_mesh_design(tmp_path / "nope.obj")


# ---------------------------------------------------------------- URDF / SDF

_URDF = """<?xml version="1.0"?>
<robot name="site">
  <link name="base"/>
  <link name="wall_north">
    <visual>
      <origin xyz="0 0 1.5" rpy="0 0 {half_pi}"/>
      <geometry><box size="4 0.2 3"/></geometry>
    </visual>
  </link>
  <link name="door_1">
    <visual>
      <origin xyz="0 0 1"/>
      <geometry><mesh filename="package://mypkg/meshes/{door}" scale="0.001 0.001 0.001"/></geometry>
    </visual>
  </link>
  <joint name="j_wall" type="fixed">
    <parent link="base"/><child link="wall_north"/><origin xyz="2 5 0" rpy="0 0 0"/>
  </joint>
  <joint name="j_door" type="revolute">
    <parent link="wall_north"/><child link="door_1"/><origin xyz="0 -2 0" rpy="0 0 {half_pi}"/>
  </joint>
</robot>
"""


def _urdf_package(tmp_path, door="door.stl"):
    pkg = tmp_path / "ws" / "src" / "mypkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    trimesh.creation.box((1000.0, 100.0, 2000.0)).export(pkg / "meshes" / "door.stl")  # millimetres
    urdf = pkg / "urdf" / "site.urdf"
    urdf.write_text(_URDF.format(half_pi=repr(math.pi / 2), door=door))
    return urdf


def test_urdf_links_in_world_coordinates(tmp_path):
    d = read_urdf_design(_urdf_package(tmp_path))
    els = _by_name(d)
    assert set(els) == {"wall_north", "door_1"} and d.metadata["no_geometry"] == 1
    assert els["wall_north"]["class"] == S3DIS.id_of("wall") and els["door_1"]["class"] == S3DIS.id_of("door")
    assert all(e["kind"] == "urdf-link" for e in d.elements)
    np.testing.assert_allclose(_bounds(d, els["wall_north"]["id"]), [[1.9, 3.0, 0.0], [2.1, 7.0, 3.0]], atol=1e-9)
    np.testing.assert_allclose(_bounds(d, els["door_1"]["id"]), [[1.95, 2.5, 0.0], [2.05, 3.5, 2.0]], atol=1e-9)


def test_urdf_missing_mesh_and_bad_xml_raise(tmp_path):
    with pytest.raises(ReadError, match="missing_door.stl"):
        read_urdf_design(_urdf_package(tmp_path, door="missing_door.stl"))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link name='a'>")
    with pytest.raises(ReadError, match="bad.urdf"):
        read_urdf_design(bad)
    odd = tmp_path / "odd.urdf"
    odd.write_text("<robot><link name='a'><visual><geometry><torus r='1'/></geometry></visual></link></robot>")
    with pytest.raises(ReadError, match="odd.urdf.*torus"):
        read_urdf_design(odd)


_SDF = """<?xml version="1.0"?>
<sdf version="1.7">
  <world name="site">
    <model name="room">
      <pose>10 0 0 0 0 0</pose>
      <link name="wall_a">
        <pose>0 0 1.5 0 0 0</pose>
        <visual name="v"><geometry><box><size>4 0.2 3</size></box></geometry></visual>
      </link>
      <link name="table_1">
        <pose>1 1 0 0 0 {half_pi}</pose>
        <visual name="top">
          <pose>0 0 0.5 0 0 0</pose>
          <geometry><mesh><uri>model://room/meshes/table.stl</uri><scale>0.5 0.5 0.5</scale></mesh></geometry>
        </visual>
      </link>
      <model name="inner">
        <pose>0 -3 0 0 0 0</pose>
        <link name="pillar_c">
          <visual name="v"><geometry><cylinder><radius>0.25</radius><length>3</length></cylinder></geometry></visual>
        </link>
      </model>
    </model>
  </world>
</sdf>
"""


def test_sdf_world_with_models_links_and_meshes(tmp_path):
    room = tmp_path / "models" / "room"
    (room / "meshes").mkdir(parents=True)
    trimesh.creation.box((2.0, 1.0, 1.0)).export(room / "meshes" / "table.stl")
    sdf = room / "model.sdf"
    sdf.write_text(_SDF.format(half_pi=repr(math.pi / 2)))
    d = read_sdf_design(sdf)
    els = _by_name(d)
    assert set(els) == {"room::wall_a", "room::table_1", "room::inner::pillar_c"}
    assert [els[n]["class"] for n in ("room::wall_a", "room::table_1", "room::inner::pillar_c")] == [
        S3DIS.id_of("wall"), S3DIS.id_of("table"), S3DIS.id_of("column")]
    assert all(e["kind"] == "sdf-link" for e in d.elements)
    np.testing.assert_allclose(_bounds(d, els["room::wall_a"]["id"]), [[8.0, -0.1, 0.0], [12.0, 0.1, 3.0]], atol=1e-9)
    np.testing.assert_allclose(_bounds(d, els["room::table_1"]["id"]),
                               [[10.75, 0.5, 0.25], [11.25, 1.5, 0.75]], atol=1e-9)
    np.testing.assert_allclose(_bounds(d, els["room::inner::pillar_c"]["id"]),
                               [[9.75, -3.25, -1.5], [10.25, -2.75, 1.5]], atol=1e-9)


# ---------------------------------------------------------------- IFC


def _ifc_model(path):
    """A small IFC4 model in millimetres: wall, slab, chair, member, and a beam without geometry."""
    from ifcopenshell.api import aggregate, context, geometry, project, root, spatial, unit

    m = project.create_file(version="IFC4")
    proj = root.create_entity(m, ifc_class="IfcProject", name="P")
    unit.assign_unit(m, units=[unit.add_si_unit(m, unit_type="LENGTHUNIT", prefix="MILLI")])
    body = context.add_context(m, context_type="Model", context_identifier="Body", target_view="MODEL_VIEW",
                               parent=context.add_context(m, context_type="Model"))
    site = root.create_entity(m, ifc_class="IfcSite", name="Site")
    storey = root.create_entity(m, ifc_class="IfcBuildingStorey", name="L0")
    aggregate.assign_object(m, relating_object=proj, products=[site])
    aggregate.assign_object(m, relating_object=site, products=[storey])

    def place(product, rep, xyz):
        geometry.assign_representation(m, product=product, representation=rep)
        mat = np.eye(4)
        mat[:3, 3] = xyz
        geometry.edit_object_placement(m, product=product, matrix=mat, is_si=True)
        spatial.assign_container(m, relating_structure=storey, products=[product])

    # The API takes SI lengths (metres) and writes them in the project unit (mm).
    wall = root.create_entity(m, ifc_class="IfcWall", name="Wall A")
    place(wall, geometry.add_wall_representation(m, context=body, length=5.0, height=3.0, thickness=0.2), (1, 2, 0))
    slab = root.create_entity(m, ifc_class="IfcSlab", name="Floor", predefined_type="FLOOR")
    place(slab, geometry.add_slab_representation(m, context=body, depth=0.2,
                                                 polyline=[(0, 0), (6, 0), (6, 4), (0, 4)]), (0, 0, -0.2))
    chair = root.create_entity(m, ifc_class="IfcFurniture", name="Chair")
    place(chair, geometry.add_wall_representation(m, context=body, length=0.5, height=0.9, thickness=0.5), (3, 3, 0))
    member = root.create_entity(m, ifc_class="IfcMember", name="Brace")
    place(member, geometry.add_wall_representation(m, context=body, length=1, height=0.1, thickness=0.1), (4, 1, 1))
    root.create_entity(m, ifc_class="IfcBeam", name="no geometry")
    m.write(str(path))
    return path


def test_ifc_elements_classes_and_metre_bounds(tmp_path):
    d = read_ifc_design(_ifc_model(tmp_path / "site.ifc"))
    els = _by_name(d)
    assert list(els) == ["Wall A", "Floor", "Chair", "Brace"]
    assert [e["id"] for e in d.elements] == [0, 1, 2, 3]
    assert [els[n]["class"] for n in els] == [S3DIS.id_of("wall"), S3DIS.id_of("floor"), S3DIS.id_of("chair"), IGNORE]
    assert els["Wall A"]["kind"] == els["Wall A"]["ifc_type"] == "IfcWall" and len(els["Wall A"]["global_id"]) == 22
    np.testing.assert_allclose(_bounds(d, els["Wall A"]["id"]), [[1.0, 2.0, 0.0], [6.0, 2.2, 3.0]], atol=1e-6)
    np.testing.assert_allclose(_bounds(d, els["Floor"]["id"]), [[0.0, 0.0, -0.2], [6.0, 4.0, 0.0]], atol=1e-6)
    assert d.unmapped == {"IfcMember": 1} and d.metadata["no_geometry"] == 1
    assert d.metadata["units"] == "mm" and d.metadata["scale"] == pytest.approx(0.001)
    assert els["Wall A"]["area"] == pytest.approx(2 * (5 * 3 + 5 * 0.2 + 0.2 * 3), rel=1e-6)


def test_corrupt_ifc_raises_read_error(tmp_path):
    bad = tmp_path / "bad.ifc"
    bad.write_text("ISO-10303-21;\nHEADER;\nthis is not STEP\n")
    with pytest.raises(ReadError, match="bad.ifc"):
        read_ifc_design(bad)
    (tmp_path / "binary.ifc").write_bytes(b"\x00\x01\x02 garbage")
    with pytest.raises(ReadError, match="binary.ifc"):
        read_ifc_design(tmp_path / "binary.ifc")


def test_ifc_class_mapping_rules():
    from ifcopenshell.api import aggregate, project, root

    from lidarinspect.progress._ifc_source import ifc_class

    m = project.create_file(version="IFC4")

    def make(cls, name=None, pt=None):
        return root.create_entity(m, ifc_class=cls, name=name, predefined_type=pt)

    roof, roof_slab = make("IfcRoof"), make("IfcSlab", "Slab 1")
    aggregate.assign_object(m, relating_object=roof, products=[roof_slab])
    curtain, plate = make("IfcCurtainWall"), make("IfcPlate")
    aggregate.assign_object(m, relating_object=curtain, products=[plate])
    cases = {
        "ceiling": [make("IfcSlab", pt="ROOF"), make("IfcSlab", "Ceiling 1"), roof_slab, roof,
                    make("IfcCovering", pt="CEILING")],
        "floor": [make("IfcSlab", pt="FLOOR"), make("IfcCovering", pt="FLOORING")],
        "wall": [make("IfcWallStandardCase"), curtain, plate],
        "table": [make("IfcFurniture", "Office Desk")],
        "clutter": [make("IfcFurniture", "Lamp")],
    }
    for cls, ents in cases.items():
        assert [ifc_class(e) for e in ents] == [S3DIS.id_of(cls)] * len(ents), cls
    assert ifc_class(make("IfcRailing")) == ifc_class(make("IfcMember")) == IGNORE


def test_each_source_becomes_a_labelled_reference_cloud(tmp_path):
    """STL, URDF and IFC through load_reference: area-uniform points carrying the elements' classes."""
    from lidarinspect.progress import load_reference

    stl = tmp_path / "wall.stl"
    trimesh.creation.box((4000.0, 200.0, 3000.0)).export(stl)
    ref = load_reference(stl, spacing=0.05, units="mm", default_class="wall")
    area = 2 * (4 * 0.2 + 4 * 3 + 0.2 * 3)
    assert len(ref.cloud) == pytest.approx(area / 0.05**2, rel=0.03)
    assert set(np.unique(ref.cloud.label)) == {S3DIS.id_of("wall")}
    ref = load_reference(_urdf_package(tmp_path), spacing=0.05)
    names = {e["name"]: e for e in ref.elements.values()}
    door = ref.cloud.points[ref.cloud.fields["element_id"] == names["door_1"]["id"]]
    assert np.all(door >= [1.95 - 1e-6, 2.5 - 1e-6, -1e-6]) and np.all(door <= [2.05 + 1e-6, 3.5 + 1e-6, 2.0 + 1e-6])
    assert set(ref.cloud.label[ref.cloud.fields["element_id"] == names["door_1"]["id"]]) == {S3DIS.id_of("door")}
    ref = load_reference(_ifc_model(tmp_path / "site.ifc"), spacing=0.05)
    assert ref.unmapped == {"IfcMember": 1}
    by = {e["name"]: e for e in ref.elements.values()}
    assert by["Wall A"]["points"] == pytest.approx(by["Wall A"]["area"] / 0.05**2, rel=0.03)
    assert set(np.unique(ref.cloud.label)) == {S3DIS.id_of("wall"), S3DIS.id_of("floor"), S3DIS.id_of("chair"), 255}
