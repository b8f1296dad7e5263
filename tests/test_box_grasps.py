"""Grasp hypotheses from box faces (mg.box_hypotheses / mg.box_grasps) and the scene pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.candidates.box_grasps import FINGER_CLEARANCE, REJECT_REASONS, scene_box_grasps
from mjxgrasp.candidates.support import support_plane_array

N = 2048
JAW = mg.ParallelJaw()                       # 85 mm stroke, 30 mm pads
CUP = mg.SuctionCup()                        # 20 mm diameter


def box_on_table(size, centre_xy=(0.0, 0.0), n: int = N, noise: float = 0.0, seed: int = 0) -> mg.BoxSet:
    """Boxes of the surface points of an axis-aligned box standing on the table z = 0."""
    m = trimesh.creation.box(size)
    m.apply_translation((*centre_xy, size[2] / 2))
    pts = np.asarray(m.sample(n, seed=seed))
    pts = pts + np.random.default_rng(seed).normal(0.0, noise, pts.shape) if noise else pts
    return mg.decompose_boxes(pts)


@pytest.fixture(scope="module")
def cube():
    return box_on_table((0.05, 0.05, 0.05))


@pytest.fixture(scope="module")
def tall():
    return box_on_table((0.04, 0.04, 0.12))


def reasons(hyp) -> dict:
    return hyp.counts()


def test_cube_gives_12_hypotheses_minus_the_table_face(cube):
    free = mg.box_hypotheses(cube, JAW)
    assert reasons(free)["kept"] == 12                            # 6 faces x 2 closing directions
    on_table = mg.box_hypotheses(cube, JAW, support=0.0)
    assert reasons(on_table)["kept"] == 10 and reasons(on_table)["on support"] == 2
    down = on_table.grasps.approach[on_table.rejected == REJECT_REASONS.index("on support")]
    np.testing.assert_allclose(down, np.tile([0.0, 0.0, 1.0], (2, 1)), atol=1e-5)   # approach from below


def test_no_two_jaw_hypotheses_are_the_same_grasp(cube):
    """A jaw is the same after a half turn about its approach: of the seed's 4 orientations per
    face (closing along +-e_j, +-e_k) the two pairs are one grasp each, and one of each is kept."""
    hyp = mg.box_hypotheses(cube, JAW)
    g = hyp.grasps.take(hyp.grasps.valid)                        # the cube's one box, not the padding slots
    closing = g.rotation[:, :, 0].astype(np.float64)
    for i in range(len(g)):
        for j in range(i + 1, len(g)):
            same_place = np.allclose(g.position[i], g.position[j], atol=1e-6)
            same_axis = abs(closing[i] @ closing[j]) > 0.999 and g.approach[i] @ g.approach[j] > 0.999
            assert not (same_place and same_axis), (i, j)
    assert len(g) == 12 and np.all(np.bincount(hyp.face[hyp.grasps.valid]) == 2)


def test_cube_wider_than_the_aperture_has_no_jaw_hypothesis():
    big = box_on_table((0.1, 0.1, 0.1))
    hyp = mg.box_hypotheses(big, JAW, support=0.0)
    assert reasons(hyp)["kept"] == 0 and reasons(hyp)["too wide"] == 10
    assert len(mg.box_grasps(big, JAW, support=0.0)) == 0


def test_tall_box_is_only_graspable_across_its_narrow_sides(tall):
    hyp = mg.box_hypotheses(tall, JAW, support=0.0)
    kept = hyp.rejected == 0
    assert kept.sum() == 6 and reasons(hyp)["too wide"] == 4    # top 2 + 4 sides x 1 horizontal closing
    g = hyp.grasps
    assert g.n_valid == 12 and np.all(hyp.width[kept] < 0.045)
    closing = g.rotation[kept][:, :, 0]
    np.testing.assert_allclose(closing[:, 2], 0.0, atol=1e-4)    # never closes along the 120 mm height


def test_jaw_frames_and_tcp_depth(tall):
    hyp = mg.box_hypotheses(tall, JAW)
    g = hyp.grasps.take(hyp.kept)
    rot = g.rotation[g.valid].astype(np.float64)
    np.testing.assert_allclose(np.swapaxes(rot, 1, 2) @ rot, np.tile(np.eye(3), (len(rot), 1, 1)), atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-5)
    np.testing.assert_allclose(rot[:, :, 2], g.approach[g.valid], atol=1e-6)
    top = g.valid & np.isclose(g.approach[:, 2], -1.0, atol=1e-4)
    np.testing.assert_allclose(g.position[top][:, 2], 0.12 - 0.5 * JAW.pad[0], atol=1e-3)   # pads from the top down
    side = g.valid & np.isclose(g.approach[:, 0], -1.0, atol=1e-4)
    np.testing.assert_allclose(g.position[side][:, 0], 0.02 - 0.5 * JAW.pad[0], atol=1e-3)  # from the +x face
    assert set(np.unique(hyp.face[hyp.kept])) == set(range(6))


def test_suction_one_hypothesis_per_face_and_small_faces_removed():
    cube = box_on_table((0.05, 0.05, 0.05))
    hyp = mg.box_hypotheses(cube, CUP, support=0.0)
    assert reasons(hyp)["kept"] == 5
    flat = box_on_table((0.08, 0.06, 0.015))                       # 15 mm sides: narrower than the 20 mm cup
    hyp = mg.box_hypotheses(flat, CUP, support=0.0)
    assert reasons(hyp)["kept"] == 1 and reasons(hyp)["too small"] == 4
    g = hyp.grasps.take(hyp.kept)
    np.testing.assert_allclose(g.approach, [[0.0, 0.0, -1.0]], atol=1e-5)
    np.testing.assert_allclose(g.position, [[0.0, 0.0, 0.015]], atol=5e-4)


def test_suction_point_lands_on_the_noisy_surface_not_on_the_outliers():
    noisy = box_on_table((0.08, 0.06, 0.04), noise=0.0015, n=4 * N)
    top_face = noisy.centres[0, 0] + noisy.rotations[0, 0] @ (noisy.half_extents[0, 0] * [0, 0, 1])
    assert abs(abs(top_face[2]) - 0.04) > 0.003                    # the box reaches the outliers (~ +-3 sigma)
    g = mg.box_grasps(noisy, CUP, support=0.0)
    top = g.position[np.isclose(g.approach[:, 2], -1.0, atol=1e-3)]
    assert len(top) == 1 and abs(top[0, 2] - 0.04) < 0.0007      # the median surface under the cup


def test_viewpoint_keeps_only_faces_turned_to_it(cube):
    hyp = mg.box_hypotheses(cube, JAW, viewpoint=(0.0, 0.0, 1.0))
    kept = hyp.rejected == 0
    assert kept.sum() == 2 and np.allclose(hyp.grasps.approach[kept], [0.0, 0.0, -1.0], atol=1e-5)
    assert reasons(hyp)["not visible"] == 10
    side_view = mg.box_hypotheses(cube, JAW, viewpoint=(1.0, -1.0, 1.0))
    assert side_view.rejected.tolist().count(0) == 6                 # +x, -y and top faces


def test_faces_between_adjacent_boxes_are_occluded():
    t = trimesh.util.concatenate([trimesh.creation.box((0.2, 0.04, 0.04)),
                                  trimesh.creation.box((0.04, 0.04, 0.15)).apply_translation((0, 0, -0.095))])
    boxes = mg.decompose_boxes(np.asarray(t.sample(N, seed=0)))
    assert boxes.counts[0] == 2
    hyp = mg.box_hypotheses(boxes, CUP)
    occluded = hyp.rejected == REJECT_REASONS.index("occluded")
    assert occluded.sum() == 2                                     # the stem's top and the bar's bottom
    np.testing.assert_allclose(np.abs(hyp.grasps.approach[occluded][:, 2]), 1.0, atol=1e-4)
    probe = hyp.grasps.position[occluded]
    np.testing.assert_allclose(probe[:, :2], 0.0, atol=2e-3)
    np.testing.assert_allclose(probe[:, 2], -0.02, atol=2e-3)      # both at the joint


def test_finger_clearance_raises_or_blocks_top_down_jaw_grasps():
    low = box_on_table((0.06, 0.04, 0.016))                        # 16 mm tall: open pads would hit the table
    hyp = mg.box_hypotheses(low, JAW, support=0.0, finger_clearance=FINGER_CLEARANCE)
    top = hyp.grasps.approach[:, 2] < -0.99
    assert np.all(hyp.rejected[top] == REJECT_REASONS.index("blocked"))
    high = box_on_table((0.06, 0.04, 0.04))
    hyp = mg.box_hypotheses(high, JAW, support=0.0, finger_clearance=FINGER_CLEARANCE)
    top = (hyp.grasps.approach[:, 2] < -0.99) & (hyp.rejected == 0)
    assert top.sum() == 2
    lowest = hyp.grasps.position[top][:, 2] - 0.5 * JAW.pad[0]
    assert np.all(lowest >= FINGER_CLEARANCE - 1e-4)
    np.testing.assert_allclose(hyp.grasps.position[top][:, 2], 0.04 - 0.5 * JAW.pad[0], atol=1e-3)   # room: full depth
    mid = box_on_table((0.06, 0.04, 0.025))                        # room for a raised TCP
    hyp = mg.box_hypotheses(mid, JAW, support=0.0, finger_clearance=FINGER_CLEARANCE)
    top = (hyp.grasps.approach[:, 2] < -0.99) & (hyp.rejected == 0)
    assert top.sum() == 2
    np.testing.assert_allclose(hyp.grasps.position[top][:, 2], 0.5 * JAW.pad[0] + FINGER_CLEARANCE, atol=1e-3)


def test_ranking_prefers_top_faces_and_comes_sorted(cube, tall):
    g = mg.box_grasps(cube, CUP, support=0.0)                      # equal faces: gravity decides
    assert np.all(np.diff(g.score) <= 0) and np.all((g.score >= 0) & (g.score <= 1))
    assert g.approach[0, 2] < -0.99 and np.all(g.score[1:] < g.score[0] - 0.1)
    side = mg.box_grasps(tall, CUP, support=0.0)                   # large faces near the centroid win
    assert abs(side.approach[0, 2]) < 1e-3
    jaw = mg.box_grasps(tall, JAW, support=0.0)
    assert np.all(np.diff(jaw.score) <= 0) and jaw.frame == "world" and jaw.n_valid == len(jaw)


def test_support_plane_forms():
    np.testing.assert_allclose(support_plane_array(0.1, "world"), [0, 0, 1, -0.1])
    np.testing.assert_allclose(support_plane_array([0, 0, 2.0, -0.2], "world"), [0, 0, 1, -0.1])
    plane = mg.SupportPlane(np.array([0.0, -1.0, 0.0]), 0.5, np.zeros((2, 2), bool))
    np.testing.assert_allclose(support_plane_array(plane, "camera"), [0, -1, 0, 0.5])
    with pytest.raises(ValueError, match="^support: expected a SupportPlane only with boxes in the camera"):
        support_plane_array(plane, "world")
    with pytest.raises(ValueError, match="^support: expected a plane"):
        support_plane_array([0, 0, 0, 1.0], "world")


def test_bad_arguments_name_the_argument(cube):
    with pytest.raises(ValueError, match="^boxes: expected an mjxgrasp.BoxSet"):
        mg.box_grasps(np.zeros((1, 3)), JAW)
    with pytest.raises(ValueError, match="^gripper: expected"):
        mg.box_grasps(cube, "jaw")
    with pytest.raises(ValueError, match="^viewpoint: expected"):
        mg.box_grasps(cube, JAW, viewpoint=(0, 1))
    with pytest.raises(ValueError, match="^finger_clearance: expected None unless a support"):
        mg.box_grasps(cube, JAW, finger_clearance=0.002)
    with pytest.raises(ValueError, match="^finger_clearance: expected metres >= 0"):
        mg.box_grasps(cube, JAW, support=0.0, finger_clearance=-0.01)


@pytest.fixture(scope="module")
def scene_result():
    scene = mg.Scene.packaged_food(6, seed=0)
    return scene, scene_box_grasps(scene, JAW, seed=0)


def test_scene_boxes_match_the_objects(scene_result):
    scene, (boxes, hyp) = scene_result
    assert sorted(boxes.labels.tolist()) == list(range(len(scene.objects)))       # all seen from above
    for o, label in enumerate(boxes.labels):
        assert 1 <= boxes.counts[o] <= 3
        true = np.prod(2 * np.asarray(scene.objects[label].half_extents()))
        assert 0.5 * true <= boxes.volumes[o].sum() <= 2.0 * true, scene.objects[label].name
        pose = scene.object_poses()[label]
        assert boxes.contains(pose[None, :3], 0.01)[o].any()                      # the object's centre
    assert hyp.kept.sum() > 0 and hyp.grasps.frame == "world"


def test_scene_box_grasps_label_on_the_c_engine(scene_result):
    scene, (_, hyp) = scene_result
    grasps = hyp.grasps.take(hyp.kept).top(6)
    out = mg.evaluate(scene, grasps, JAW, backend="mujoco", workers=1)
    assert out.counts()["held"] >= 3                                               # top-down grasps of boxes


def test_boxes_and_ranked_hypotheses_in_rerun(tmp_path):
    pytest.importorskip("rerun.chunk", reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")
    from rrd_reading import as_array, read_recording

    from mjxgrasp import log

    t = trimesh.util.concatenate([trimesh.creation.box((0.2, 0.04, 0.04)),
                                  trimesh.creation.box((0.04, 0.04, 0.15)).apply_translation((0, 0, -0.095))])
    points = np.asarray(t.sample(N, seed=0))
    boxes = mg.decompose_boxes(points, labels=[4])
    grasps = mg.box_grasps(boxes, CUP)
    in_camera = mg.decompose_boxes(points, labels=[4], frame="camera")      # drawn in the camera's frame
    path = tmp_path / "boxes.rrd"
    rec = log.recording(path=path)
    log.log_boxes(rec, boxes)
    log.log_box_grasps(rec, grasps)
    log.log_boxes(rec, in_camera)
    log.log_box_grasps(rec, mg.box_grasps(in_camera, CUP))
    rec.disconnect()
    data, _ = read_recording(str(path), with_types=False)
    for entity in ("/world/camera/boxes/object_4/boxes", "/world/camera/boxes/object_4/points",
                   "/world/camera/box_grasps/approach"):
        assert entity in data, entity
    logged = data["/world/boxes/object_4/boxes"]
    np.testing.assert_allclose(as_array(logged["Boxes3D:half_sizes"], 3), boxes.half_extents[0, :2], atol=1e-6)
    np.testing.assert_allclose(as_array(logged["Boxes3D:centers"], 3), boxes.centres[0, :2], atol=1e-6)
    points = data["/world/boxes/object_4/points"]
    colors = np.asarray(points["Points3D:colors"].as_py(), np.uint32)
    box_colors = np.asarray(logged["Boxes3D:colors"].as_py(), np.uint32)
    np.testing.assert_array_equal(colors, box_colors[boxes.membership[0]])   # each point in its box's colour
    arrows = data["/world/box_grasps/approach"]
    assert arrows["Arrows3D:labels"].as_py() == [f"rank {i}" for i in range(len(grasps))]
    tips = as_array(arrows["Arrows3D:origins"], 3) + as_array(arrows["Arrows3D:vectors"], 3)
    np.testing.assert_allclose(tips, grasps.position, atol=1e-6)
    ranks = np.asarray(arrows["Arrows3D:colors"].as_py(), np.uint32)
    assert ranks[0] == int.from_bytes(bytes([*log.viridis(1.0), 255]), "big")            # best = brightest
    with pytest.raises(ValueError, match="^boxes: expected an mjxgrasp.BoxSet"):
        log.log_boxes(rec, grasps)


def test_boxes_from_a_depth_frame_segment(box_scene):
    """The conftest box (100 x 80 x 60 mm, top at z = 0.06 m) seen from above: its pixels, filled
    down to the table, give one box of its size; the top-down grasps land on its top."""
    from mjxgrasp.candidates.boxes import extrude_to_support, object_points

    frame, seg = box_scene
    points = object_points(frame, seg, max_points=2048)
    assert list(points) == [0] and len(points[0]) == 2048
    np.testing.assert_allclose(points[0][:, 2], 0.06, atol=1e-4)       # only the top is seen
    boxes = mg.decompose_boxes([extrude_to_support(points[0], [0.0, 0.0, 1.0, 0.0])])
    assert boxes.counts.tolist() == [1]
    np.testing.assert_allclose(np.sort(2 * boxes.half_extents[0, 0]), [0.06, 0.08, 0.1], atol=0.003)
    camera = frame.camera.pose[:3, 3]
    hyp = mg.box_hypotheses(boxes, CUP, viewpoint=camera, support=0.0)
    top = hyp.grasps.take(hyp.kept)
    assert len(top) == 1 and abs(top.position[0, 2] - 0.06) < 1e-3 and top.approach[0, 2] < -0.999
    with pytest.raises(ValueError, match="^labels: expected an integer array"):
        object_points(frame, seg[:10])
