"""Bad geometry, grasps and scenes are clear ValueErrors naming the argument (issue 18): point clouds
in millimetres, non-finite points and mesh vertices, zero approach vectors, a viewpoint inside the
boxes, non-numbers in grasp fields, and scenes whose start state cannot happen. No JAX compiles."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.world.scene import PENETRATION_TOL

TOP_DOWN = np.diag([1.0, -1.0, -1.0])            # closing x, approach -z


# ---- units of point clouds and objects ------------------------------------------------------------

def _cube_points(side: float, n: int = 300, seed: int = 0) -> np.ndarray:
    """(n, 3) surface points of an axis-aligned cube of ``side`` (in the caller's unit)."""
    return np.asarray(trimesh.creation.box((side,) * 3).sample(n, seed=seed))


@pytest.mark.parametrize("side_mm", [40.0, 2.5e3, 120e3])       # a 4 cm pack, a 2.5 m crate, the 120 m box
def test_point_cloud_in_millimetres_is_refused_with_the_fix(side_mm):
    with pytest.raises(ValueError, match=r"^points: expected .*at most 2 m across.*multiply by 0\.001"):
        mg.decompose_boxes(_cube_points(side_mm))


def test_the_millimetre_set_of_several_is_named():
    sets = [_cube_points(0.04), _cube_points(40.0), _cube_points(0.05)]
    with pytest.raises(ValueError,
                       match=r"^points\[1\]: expected .*multiply by 0\.001\), got points (39\.\d|40) m across"):
        mg.decompose_boxes(sets)                                # the 40 mm cube's points span its side


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_points_are_refused(bad):
    pts = _cube_points(0.04)
    pts[[3, 10]] = bad
    with pytest.raises(ValueError, match=r"^points: expected finite coordinates.*2 points with NaN or inf"):
        mg.decompose_boxes(pts)


def test_object_sizes_share_the_bound():
    assert mg.Object.box((0.99, 0.1, 0.1)).size[0] == pytest.approx(0.99)        # 1.98 m: kept
    for make in (lambda: mg.Object.box((1.01, 0.1, 0.1)), lambda: mg.Object.cylinder(20.0, 35.0)):
        with pytest.raises(ValueError, match=r"^size: expected .*at most 2 m across.*millimetres"):
            make()


# ---- mesh vertices ----------------------------------------------------------------------------

def _write_obj(path, vertices, faces) -> None:
    """An OBJ file written as is (trimesh's exporter would drop non-finite vertices)."""
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_mesh_with_non_finite_vertices_is_refused(tmp_path, bad):
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    vertices = box.vertices.astype(str)
    vertices[5, 1] = bad
    _write_obj(tmp_path / "broken.obj", vertices, box.faces)
    with pytest.raises(ValueError, match=r"^path: expected a mesh with finite vertex coordinates for 'carton'.*"
                                         r"broken\.obj.*1 vertices of NaN or inf \(first: vertex 5\)"):
        mg.Object.from_mesh(tmp_path / "broken.obj", name="carton")


@pytest.mark.parametrize("suffix", ["obj", "stl"])
def test_a_finite_mesh_keeps_its_exact_mass(tmp_path, suffix, recwarn):
    """The unprocessed read is processed as before: an STL's triangle soup is merged, watertight."""
    trimesh.creation.box((0.1, 0.06, 0.04)).export(tmp_path / f"carton.{suffix}")
    obj = mg.Object.from_mesh(tmp_path / f"carton.{suffix}", density=500.0)
    assert obj.mass == pytest.approx(500.0 * 0.1 * 0.06 * 0.04, rel=1e-6)      # STL: float32
    assert not [w for w in recwarn if "watertight" in str(w.message)]


# ---- approach vectors and viewpoints -------------------------------------------------------------

@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf])
def test_zero_or_non_finite_approach_names_the_rows(bad):
    approach = np.array([[0.0, 0.0, -1.0], [bad, bad, bad], [0.0, 1.0, 0.0], [0.0, 0.0, bad]])
    if bad == 0.0:
        approach[3] = 0.0
    with pytest.raises(ValueError, match=r"^approach: expected finite non-zero vectors.*rows 1, 3$"):
        mg.frames_from_approach(approach)


def test_approach_shape_and_reference_are_checked():
    with pytest.raises(ValueError, match=r"^approach: expected an \(N, 3\) array"):
        mg.frames_from_approach(np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match=r"^reference: expected a non-zero"):
        mg.frames_from_approach(np.array([[0.0, 0.0, 1.0]]), reference=np.zeros(3))


def test_approach_of_any_length_gives_the_unit_frame():
    """Non-unit approaches and references are normalised (a reference of length 2 used to be
    compared with the 0.99 threshold unnormalised)."""
    r = mg.frames_from_approach(np.array([[0.0, 0.0, -5.0], [2.0, 0.0, 0.0]]), reference=np.array([2.0, 0.0, 0.0]))
    np.testing.assert_allclose(r[:, :, 2], [[0, 0, -1], [1, 0, 0]], atol=1e-7)
    np.testing.assert_allclose(r[0, :, 0], [1, 0, 0], atol=1e-7)                # the reference, projected
    np.testing.assert_allclose(r[1, :, 0], [0, 1, 0], atol=1e-7)                # along it: the y axis instead


def _two_boxes() -> mg.BoxSet:
    """Two 40 mm cubes of two objects (labels 7 and 9), centred at x = -0.1 and x = +0.1, z = 0.02."""
    centres = np.array([[[-0.1, 0.0, 0.02]], [[0.1, 0.0, 0.02]]])
    half = np.full((2, 1, 3), 0.02)
    return mg.BoxSet(centres, np.tile(np.eye(3), (2, 1, 1, 1)), half, np.ones((2, 1), bool),
                     np.zeros((2, 4, 3)), np.zeros((2, 4), np.int32), labels=np.array([7, 9]))


@pytest.mark.parametrize("gripper", [mg.ParallelJaw(), mg.SuctionCup()], ids=["jaw", "cup"])
@pytest.mark.parametrize("viewpoint, where", [((0.1, 0.0, 0.02), "box 0 of object 9"),        # the box centre
                                              ((-0.09, 0.01, 0.005), "box 0 of object 7"),     # inside, off-centre
                                              ((0.12, 0.0, 0.04), "box 0 of object 9")])       # on its top corner edge
def test_viewpoint_inside_a_box_is_refused(gripper, viewpoint, where):
    with pytest.raises(ValueError, match=rf"^viewpoint: expected a camera position outside every box.*{where}$"):
        mg.box_grasps(_two_boxes(), gripper, viewpoint=viewpoint)


def test_viewpoint_between_and_above_the_boxes_gives_grasps():
    boxes = _two_boxes()
    above = mg.box_hypotheses(boxes, mg.SuctionCup(), viewpoint=(0.0, 0.0, 0.6))
    assert above.counts()["kept"] == 4                      # each cube: its top and the side facing the other
    between = mg.box_grasps(boxes, mg.SuctionCup(), viewpoint=(0.0, 0.0, 0.02))      # the boxes' centre, in neither
    assert len(between) == 2 and np.allclose(np.abs(between.approach[:, 0]), 1.0)     # the facing sides
    with pytest.raises(ValueError, match=r"^viewpoint: expected finite"):
        mg.box_grasps(boxes, mg.SuctionCup(), viewpoint=(np.nan, 0.0, 0.5))


# ---- non-numbers in grasps ------------------------------------------------------------------------

def _grasps(n: int = 3) -> mg.GraspSet:
    pos = np.c_[np.arange(n) * 0.01, np.zeros(n), np.full(n, 0.04)]
    return mg.GraspSet(pos, rotation=np.tile(TOP_DOWN, (n, 1, 1)), score=np.arange(n, dtype=float))


@pytest.mark.parametrize("field, row, value", [
    ("position", 1, [0.0, 0.0, "0.04"]), ("position", 2, None), ("position", 0, [0.0, 0.0]),
    ("approach", 2, ["0", "0", "-1"]), ("rotation", 1, "identity"), ("rotation", 0, [[1, 0, 0], [0, -1, 0]]),
    ("score", 2, "high"), ("uv", 0, [None, 3.0])])
def test_non_numbers_in_a_grasp_field_name_the_field_and_row(field, row, value):
    g = _grasps()
    values = {f: getattr(g, f).tolist() for f in ("position", "approach", "rotation", "score", "uv")}
    values[field][row] = value
    with pytest.raises(ValueError, match=rf"^{field}: expected real numbers .*, got row {row}: "):
        mg.GraspSet(**values, valid=g.valid)


def test_grasps_from_records_and_json_name_the_field_and_row(tmp_path):
    g = _grasps()
    g.to_json(tmp_path / "g.json")
    back = mg.GraspSet.from_json(tmp_path / "g.json")
    np.testing.assert_allclose(back.position, g.compact().position)
    np.testing.assert_array_equal(back.score, [2.0, 1.0, 0.0])
    assert np.all(np.isnan(back.uv)) and back.frame == "world"
    records = json.loads((tmp_path / "g.json").read_text())
    records[2]["rotation"][1][1] = "-1"
    with pytest.raises(ValueError, match=r"^rotation: expected real numbers .*row 2: "):
        mg.GraspSet.from_records(records)
    records[2]["rotation"][1][1] = -1.0
    records[1]["position"] = "origin"
    (tmp_path / "bad.json").write_text(json.dumps(records))
    with pytest.raises(ValueError, match=r"^position: expected real numbers .*row 1: 'origin'"):
        mg.GraspSet.from_json(tmp_path / "bad.json")
    del records[0]["approach"]
    with pytest.raises(ValueError, match=r"^records: expected dicts with position, approach, rotation.*record 0"):
        mg.GraspSet.from_records(records)
    with pytest.raises(ValueError, match=r"^records: expected a list"):
        mg.GraspSet.from_records(records[1])
    assert len(mg.GraspSet.from_records([])) == 0


def test_to_json_is_strict_and_atomic(tmp_path):
    path = tmp_path / "g.json"
    path.write_text("previous")
    _grasps().to_json(path)                                      # uv NaN: null, not NaN
    json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert [p.name for p in tmp_path.iterdir()] == ["g.json"]    # no temporary file left


# ---- scenes built directly ------------------------------------------------------------------------

HALF = 0.02
A = mg.Object.box((HALF,) * 3, name="a")
B = mg.Object.box((HALF,) * 3, name="b")


def _pose(x, z=HALF, quat=(1.0, 0.0, 0.0, 0.0), y=0.0):
    return [x, y, z, *quat]


@pytest.mark.parametrize("poses", [np.zeros((1, 7)), np.zeros((2, 3)), np.zeros((2, 7, 1)), np.zeros(14),
                                   [_pose(0.0), ["0.1", 0, 0.02, 1, 0, 0, 0]]],
                         ids=["one row", "positions only", "3-d", "flat", "strings"])
def test_scene_poses_of_the_wrong_shape_or_type(poses):
    with pytest.raises(ValueError, match=r"^poses: expected an \(2, 7\) array"):
        mg.Scene((A, B), "table", poses)


@pytest.mark.parametrize("column", [0, 2, 3, 6])
def test_scene_nan_pose_names_the_object(column):
    poses = np.array([_pose(-0.1), _pose(0.1)])
    poses[1, column] = np.nan
    with pytest.raises(ValueError, match=r"^poses: expected finite poses, got .*1 'b'$"):
        mg.Scene((A, B), "table", poses)


@pytest.mark.parametrize("quat", [(2.0, 0, 0, 0), (0.0, 0, 0, 0), (0.9, 0, 0, 0), (0.5, 0.5, 0.5, 0.6)])
def test_scene_quaternion_far_from_unit_is_refused(quat):
    with pytest.raises(ValueError, match=r"^poses: expected unit quaternions.*for object 1 'b'"):
        mg.Scene((A, B), "table", np.array([_pose(-0.1), _pose(0.1, quat=quat)]))


def test_scene_quaternion_near_unit_is_normalised():
    s = 0.707                                                     # cos 45 deg rounded to 3 digits
    scene = mg.Scene((A, B), "table", np.array([_pose(-0.1), _pose(0.1, quat=(s, 0.0, 0.0, s))]))
    np.testing.assert_allclose(scene.poses[1, 3:], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    assert scene.poses.dtype == np.float64


@pytest.mark.parametrize("gap, deep", [(-0.01, 10.0), (-0.003, 3.0)])
def test_scene_two_boxes_overlapping_are_refused(gap, deep):
    poses = np.array([_pose(0.0), _pose(2 * HALF + gap)])
    with pytest.raises(ValueError, match=rf"^poses: expected objects that do not interpenetrate .*, "
                                         rf"got 0 'a' and 1 'b' overlapping by {deep:g} mm$"):
        mg.Scene((A, B), "table", poses)


def test_scene_box_inside_another_is_refused():
    small = mg.Object.box((0.005,) * 3, name="small")
    with pytest.raises(ValueError, match=r"^poses: .*got 0 'a' and 1 'small' overlapping"):
        mg.Scene((A, small), "table", np.array([_pose(0.0), _pose(0.0)]))


@pytest.mark.parametrize("support", ["table", "tray", "bin"])
def test_scene_box_sunk_into_the_support_is_refused(support):
    poses = np.array([_pose(-0.05), _pose(0.05, z=HALF - 0.005)])         # b 5 mm into the floor
    with pytest.raises(ValueError, match=rf"^poses: .*got 1 'b' and the {support} overlapping by 5 mm$"):
        mg.Scene((A, B), support, poses)


def test_scene_box_through_a_tray_wall_is_refused():
    with pytest.raises(ValueError, match=r"^poses: .*got 0 'a' and the tray overlapping"):
        mg.Scene((A,), "tray", np.array([_pose(0.26)]))                   # across the wall at x = 0.26


def test_scene_touching_and_resting_exactly_is_kept():
    """Two boxes side by side touching exactly, on the table; a box rotated 90 degrees about z
    touching a third; overlaps within the tolerance (a settled scene's contacts) are kept."""
    turn = (np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5))
    c = mg.Object.box((0.03, 0.01, HALF), name="c")
    poses = np.array([_pose(0.0), _pose(2 * HALF), _pose(3 * HALF + 0.01, quat=turn)])
    scene = mg.Scene((A, B, c), "table", poses)
    np.testing.assert_allclose(scene.poses, poses)
    within = PENETRATION_TOL / 2
    mg.Scene((A, B), "table", np.array([_pose(0.0, z=HALF - within), _pose(2 * HALF - within)]))


def test_scene_lying_cylinder_resting_on_its_prism_face_is_kept():
    """The check uses the trials' collision shapes: a lying 30 mm cylinder rests on an inscribed prism
    face, 0.37 mm lower than its round side, and is kept there; 1.5 mm lower it is not."""
    bottle = mg.Object.cylinder(0.03, 0.09, name="bottle")
    lying = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)
    face = 0.03 * np.cos(np.pi / 20)
    mg.Scene((bottle,), "tray", np.array([_pose(0.0, z=face, quat=lying)]))
    with pytest.raises(ValueError, match=r"^poses: .*0 'bottle' and the tray overlapping by 1\.5 mm"):
        mg.Scene((bottle,), "tray", np.array([_pose(0.0, z=face - 0.0015, quat=lying)]))


def test_scene_objects_and_seed_are_checked():
    with pytest.raises(ValueError, match=r"^objects: expected a sequence of mjxgrasp.Object"):
        mg.Scene((A, "box"), "table", np.array([_pose(0.0), _pose(0.1)]))
    with pytest.raises(ValueError, match=r"^support: expected one of"):
        mg.Scene((A,), "floor", np.array([_pose(0.0)]))
    with pytest.raises(ValueError, match=r"^seed: expected"):
        mg.Scene((A,), "table", np.array([_pose(0.0)]), seed=-1)


@pytest.mark.parametrize("support", ["tray", "table", "bin"])
def test_built_in_scenes_pass_the_start_check(support):
    scene = mg.Scene.packaged_food(6, seed=1, support=support)
    again = mg.Scene(scene.objects, scene.support, scene.poses, scene.seed)       # settled poses: kept as they are
    np.testing.assert_array_equal(again.poses, scene.poses)
    unsettled = mg.Scene.from_objects(scene.objects, support, seed=2, settle=False)
    assert np.all(unsettled.poses[:, 2] > 0)
