"""ACRONYM grasp files in and out (mjxgrasp.datasets.acronym) and the agreement report
(mjxgrasp.datasets.agreement), on a synthetic file in ACRONYM's layout whose answers are known
from its geometry: a 40 mm cube whose mesh file is in half-metres and off-centre."""

from __future__ import annotations

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

import mjxgrasp as mg  # noqa: E402
from mjxgrasp import cli  # noqa: E402
from mjxgrasp.datasets.acronym import read_acronym, write_acronym  # noqa: E402
from mjxgrasp.datasets.agreement import agreement, disagreement_table, pad_spans, wilson  # noqa: E402
from mjxgrasp.trials.protocol import FLEX_LIKE_CONFIG  # noqa: E402

SCALE = 0.5                                   # file units to metres
CENTRE = np.array([2.0, -4.0, 6.0])           # the box's centre in the file (file units)
HALF = np.array([0.02, 0.02, 0.02])           # metres
DOWN = np.diag([1.0, -1.0, -1.0])             # x closing, z approach straight down (-z)
# TCPs in the scaled mesh frame (metres): the box's centre, 15 cm beside it
TCPS = np.array([CENTRE * SCALE, CENTRE * SCALE + [0.15, 0.0, 0.0]])


def _hands(tcps: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(tcps), 1, 1))
    poses[:, :3, :3] = DOWN
    poses[:, :3, 3] = tcps - mg.ParallelJaw.franka().flange_to_tcp * DOWN[:, 2]
    return poses


@pytest.fixture(scope="module")
def acronym_file(tmp_path_factory):
    import trimesh

    root = tmp_path_factory.mktemp("acronym")
    (root / "meshes" / "Box").mkdir(parents=True)
    (root / "grasps").mkdir()
    box = trimesh.creation.box(extents=2 * HALF / SCALE)
    box.apply_translation(CENTRE)
    box.export(root / "meshes" / "Box" / "box1.obj")
    path = root / "grasps" / "Box_box1_0.5.h5"
    with h5py.File(path, "w") as f:
        f["object/file"] = "meshes/Box/box1.obj"
        f["object/scale"], f["object/mass"], f["object/friction"] = SCALE, 0.1, 1.0
        f["grasps/transforms"] = _hands(TCPS)
        f["grasps/qualities/flex/object_in_gripper"] = np.array([1, 0])
    return path


@pytest.fixture(scope="module")
def data(acronym_file):
    return read_acronym(acronym_file, decompose=False)


def test_read_places_the_object_and_its_grasps(data):
    obj = data.scene.objects[0]
    np.testing.assert_allclose(obj.half_extents(), HALF, atol=1e-9)
    assert obj.mass == pytest.approx(0.1) and obj.friction == 1.0
    body = data.scene.poses[0, :3]
    # the centre grasp's TCP is the box's centre of mass; the other 15 cm beside it, frames kept
    np.testing.assert_allclose(data.grasps.position, [body, body + [0.15, 0.0, 0.0]], atol=1e-9)
    np.testing.assert_allclose(data.grasps.rotation, np.stack([DOWN, DOWN]), atol=1e-9)
    np.testing.assert_allclose(data.mesh_pose[:3, 3], body - CENTRE * SCALE, atol=1e-9)
    assert data.success.tolist() == [True, False]
    assert body[2] - HALF[2] > 0.1                               # floats well above the unused table


def test_flex_like_trials_hold_the_box_and_miss_beside_it(data):
    out = mg.evaluate(data.scene, data.grasps, mg.ParallelJaw.franka(), backend="mujoco", workers=1,
                      config=FLEX_LIKE_CONFIG)
    assert out.names == ["held", "invalid: no contact"]
    report = agreement(out.label == 0, data.success)
    assert report.agreement == 1.0 and report.precision == 1.0 and report.recall == 1.0


def test_round_trip_keeps_the_tcps_and_the_labels(data, tmp_path):
    out = mg.evaluate(data.scene, data.grasps, mg.ParallelJaw.franka(), backend="mujoco", workers=1,
                      config=FLEX_LIKE_CONFIG)
    path = tmp_path / "relabelled.h5"
    write_acronym(path, data, data.grasps, out)
    again = read_acronym(path, data.path.parent.parent, quality="mjxgrasp", decompose=False)
    np.testing.assert_allclose(again.grasps.position, data.grasps.position, atol=1e-9)
    np.testing.assert_allclose(again.hand_poses(), _hands(TCPS), atol=1e-9)        # stored as ACRONYM's poses
    assert again.success.tolist() == (out.label == 0).tolist()
    assert read_acronym(path, data.path.parent.parent, decompose=False).success.tolist() == [True, False]  # FleX kept
    with h5py.File(path) as f:
        assert f["grasps/qualities/mjxgrasp"].attrs["engine"] == "mujoco"


def test_pad_spans_measure_what_the_pads_close_on(data):
    spans = pad_spans(data.scene.objects[0].mesh.vertices, data.scene.objects[0].mesh.faces, data.scene.poses[0],
                      data.grasps, mg.ParallelJaw.franka().stroke)
    assert spans.width[0] == pytest.approx(2 * HALF[0], abs=1e-5) and np.isnan(spans.width[1])
    assert spans.offset[0] == pytest.approx(0.0, abs=1e-6)
    text = disagreement_table(np.array([True, True]), data.success, spans)
    assert "span" in text and "miss" in text
    # 5 mm above the cube's top face the closing line misses it, the pads' lower halves do not
    above = mg.GraspSet(position=data.grasps.position[:1] + [0.0, 0.0, HALF[2] + 0.005], rotation=DOWN[None])
    jaw = mg.ParallelJaw.franka()
    line = pad_spans(data.scene.objects[0].mesh.vertices, data.scene.objects[0].mesh.faces, data.scene.poses[0],
                     above, jaw.stroke)
    pads = pad_spans(data.scene.objects[0].mesh.vertices, data.scene.objects[0].mesh.faces, data.scene.poses[0],
                     above, jaw.stroke, jaw.pad[:2])
    assert jaw.pad[0] / 2 > 0.005 and np.isnan(line.width[0]) and pads.width[0] == pytest.approx(2 * HALF[0], abs=1e-5)


def test_wilson_intervals():
    lo, hi = wilson(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and np.isnan(wilson(0, 0)[0])


def test_bad_files_name_the_argument(acronym_file, tmp_path):
    with pytest.raises(ValueError, match="^path: expected an ACRONYM grasp file"):
        read_acronym(tmp_path / "missing.h5")
    broken = tmp_path / "broken.h5"
    broken.write_bytes(b"not hdf5")
    with pytest.raises(ValueError, match="^path: expected a readable HDF5 file"):
        read_acronym(broken)
    with h5py.File(tmp_path / "partial.h5", "w") as f:
        f["object/file"] = "meshes/Box/box1.obj"
    with pytest.raises(ValueError, match="object/scale"):
        read_acronym(tmp_path / "partial.h5", acronym_file.parent.parent)
    with pytest.raises(ValueError, match="^mesh_root"):
        read_acronym(acronym_file, tmp_path)
    with pytest.raises(ValueError, match="^quality"):
        read_acronym(acronym_file, quality="isaac")


def test_acronym_command_reports_agreement(acronym_file, tmp_path, capsys):
    out = tmp_path / "labels.h5"
    assert cli.main(["acronym", str(acronym_file), "--no-decompose", "--backend", "mujoco", "--workers", "1",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "against FleX: 2 grasps: agreement 100.0%" in text and "FleX success 50%" in text
    # the box's square faces hold by Coulomb friction; the grasp beside it closes on air
    assert "at friction 1: holds 1 of 2; agrees with mjxgrasp on 100.0%, with the peer on 100.0%" in text
    assert read_acronym(out, acronym_file.parent.parent, quality="mjxgrasp", decompose=False).success.tolist() == [
        True, False]


@pytest.mark.parametrize("jaw", [mg.ParallelJaw.franka(), mg.ParallelJaw.franka_acronym()], ids=["franka", "acronym"])
def test_flange_to_tcp_is_the_models_and_the_acronym_fingers_sit_where_acronyms_do(jaw):
    """In the compiled gripper, the housing's back face lies flange_to_tcp behind the TCP; the
    ACRONYM variant's pads span its collision mesh's fingers (58.5 to 112.2 mm from the flange,
    inner faces 40 mm from the axis at the full opening)."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(jaw.standalone_mjcf())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    palm = model.geom("gripper_palm").id
    tcp = data.site("gripper_tcp").xpos
    axis = data.site("gripper_tcp").xmat.reshape(3, 3)[:, 2]                   # approach
    back = data.geom_xpos[palm] - model.geom_size[palm, 2] * axis
    assert np.dot(tcp - back, axis) == pytest.approx(jaw.flange_to_tcp, abs=1e-9)
    if jaw.pad[0] > 0.05:
        pad = model.geom("gripper_right_pad").id
        centre = np.dot(data.geom_xpos[pad] - back, axis)
        assert centre - model.geom_size[pad, 2] == pytest.approx(0.0585, abs=3e-4)
        assert centre + model.geom_size[pad, 2] == pytest.approx(0.1122, abs=3e-4)
        closing = data.site("gripper_tcp").xmat.reshape(3, 3)[:, 0]
        inner = abs(np.dot(data.geom_xpos[pad] - tcp, closing)) - model.geom_size[pad, 0]
        assert inner == pytest.approx(0.04, abs=1e-4)
