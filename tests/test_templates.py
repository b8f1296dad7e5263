"""Shape templates (seed 001): extraction pinned on a box seen from above, the distance's properties,
and the library's ranking, learning from a failure."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.kernels import templates as kt
from mjxgrasp.rankers.library import TemplateLibrary
from mjxgrasp.rankers.templates import (TemplateSpec, Templates, extract_from_points, extract_templates,
                                        hull_face_grasps)

HALF = (0.03, 0.03, 0.02)                 # a 60 x 60 x 40 mm box on a table
SPEC = TemplateSpec(n=20, cell=0.005, reach=0.05, angles=1)
TOP_DOWN = np.diag([1.0, -1.0, -1.0])
# the +x side face, approached along -x, closing axis up (template x = world z)
SIDE = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def _box_scene(half=HALF):
    return mg.Scene((mg.Object.box(half, mass=0.2),), "table", np.array([[0.0, 0.0, half[2], 1, 0, 0, 0]]))


@pytest.fixture(scope="module")
def box():
    scene = _box_scene()
    frame = scene.render_depth()
    grasps = mg.GraspSet(position=np.array([[0.0, 0.0, 2 * HALF[2]], [HALF[0], 0.0, HALF[2]]]),
                         rotation=np.stack([TOP_DOWN, SIDE]))
    return scene, frame, grasps, extract_templates(frame, grasps, frame.segmentation == 0, SPEC)


def _centres(spec):
    return (np.arange(spec.n) + 0.5 - spec.n / 2) * spec.cell


def test_the_top_face_gives_the_box_footprint_at_height_zero_on_the_table(box):
    _, _, _, t = box
    c = _centres(SPEC)
    inside = (np.abs(c)[:, None] < HALF[1] - SPEC.cell) & (np.abs(c)[None, :] < HALF[0] - SPEC.cell)
    outside = (np.abs(c)[:, None] > HALF[1] + SPEC.cell) | (np.abs(c)[None, :] > HALF[0] + SPEC.cell)
    types, heights = t.types[0], t.heights[0]
    assert np.all(types[inside] == kt.SURFACE) and np.all(types[outside] == kt.BACKGROUND)
    np.testing.assert_allclose(heights[inside], 0.0, atol=0.002)                   # the top face
    np.testing.assert_allclose(heights[outside], -2 * HALF[2], atol=0.002)         # the table, 40 mm below


def test_a_side_face_seen_from_above_is_occluded_below_the_top_edge(box):
    """Template x runs up the side face (world z = HALF[2] + x). The overhead camera sees the top
    face's edge (height 0 along +x), not the side face below it: those cells are occluded; above
    the box nothing is within reach and the camera sees past: empty; below the table top the table
    hides everything: occluded."""
    _, _, _, t = box
    c = _centres(SPEC)
    z_world = HALF[2] + c                                                # per column j
    types, heights = t.types[1], t.heights[1]
    rows = np.abs(c) < HALF[1] - SPEC.cell                               # within the face's width
    side = (z_world > 0.005) & (z_world < 2 * HALF[2] - SPEC.cell)
    assert np.all(types[np.ix_(rows, side)] == kt.OCCLUDED)
    edge = np.flatnonzero(np.abs(z_world - 2 * HALF[2]) < SPEC.cell)     # the columns either side of the top
    at_edge = types[np.ix_(rows, edge)] == kt.SURFACE
    assert np.all(at_edge.sum(axis=1) == 1)                              # the top's edge falls in one of them
    np.testing.assert_allclose(heights[np.ix_(rows, edge)][at_edge], 0.0, atol=0.002)
    above = z_world > 2 * HALF[2] + SPEC.cell
    assert np.all(types[np.ix_(rows, above)] == kt.EMPTY)
    np.testing.assert_allclose(heights[np.ix_(rows, above)], -SPEC.reach)
    below = z_world < -SPEC.cell
    assert np.all(types[np.ix_(rows, below)] == kt.OCCLUDED)


def test_a_point_cloud_with_its_viewpoint_gives_the_depth_frames_templates(box):
    scene, frame, grasps, t = box
    points = mg.camera.transform_points(frame.camera.pose, frame.points())
    is_object = (frame.segmentation == 0)[frame.observed]
    viewpoint = frame.camera.pose[:3, 3]
    p = extract_from_points(points, is_object, viewpoint, grasps, SPEC)
    same = p.types == t.types
    assert same[0].mean() > 0.97 and same[1].mean() > 0.9                 # splatting leaves a few holes
    np.testing.assert_allclose(p.heights[same], t.heights[same], atol=1e-5)


def test_the_distance_is_zero_to_itself_symmetric_and_ranks_a_shifted_copy_closer_than_another_shape(box):
    scene, frame, grasps, t = box
    d = np.asarray(kt.distance(t.heights, t.types, t.heights, t.types, SPEC.w_surface, SPEC.w_other))
    np.testing.assert_array_equal(d, 0.0)
    ab = kt.distance(t.heights[0], t.types[0], t.heights[1], t.types[1], SPEC.w_surface, SPEC.w_other)
    ba = kt.distance(t.heights[1], t.types[1], t.heights[0], t.types[0], SPEC.w_surface, SPEC.w_other)
    assert float(ab) == pytest.approx(float(ba), rel=1e-6) and float(ab) > 0
    shifted = mg.GraspSet(position=np.array([[0.002, 0.001, 2 * HALF[2]]]), rotation=TOP_DOWN[None])
    s = extract_templates(frame, shifted, frame.segmentation == 0, SPEC)
    narrow = _box_scene((0.01, HALF[1], HALF[2]))                          # a 20 x 60 mm top instead of 60 x 60
    narrow_frame = narrow.render_depth()
    top = mg.GraspSet(position=np.array([[0.0, 0.0, 2 * HALF[2]]]), rotation=TOP_DOWN[None])
    other = extract_templates(narrow_frame, top, narrow_frame.segmentation == 0, SPEC)
    near = float(kt.distance(t.heights[0], t.types[0], s.heights[0], s.types[0], SPEC.w_surface, SPEC.w_other))
    far = float(kt.distance(t.heights[0], t.types[0], other.heights[0], other.types[0], SPEC.w_surface, SPEC.w_other))
    assert near < far / 3, (near, far)


def test_a_failure_demotes_the_candidates_that_look_like_it(box):
    """Successes at the top face and the side; candidates at the top and the side score by the nearest
    success; a failure added at the side face demotes the side candidates below the top ones."""
    _, frame, grasps, t = box
    cup = mg.SuctionCup()
    library = TemplateLibrary.empty(cup, SPEC)
    library.add_success(t, grasps, cup)
    candidates = mg.GraspSet(position=np.array([[0.002, -0.002, 2 * HALF[2]], [HALF[0], 0.003, HALF[2]]]),
                             rotation=np.stack([TOP_DOWN, SIDE]))
    c = extract_templates(frame, candidates, frame.segmentation == 0, SPEC)
    before = library.scores(c)
    assert np.all(before > 0.5)
    library.add_failure(t.take([1]), grasps, cup)
    after = library.scores(c)
    assert abs(after[0] - before[0]) < 0.05 and after[1] < before[1] - 0.5 and after[1] < after[0]   # only the side
    ranked = library.rank(c, candidates, cup)
    np.testing.assert_allclose(ranked.position[0], candidates.position[0], atol=0.01)   # the top first
    assert ranked.score[0] > ranked.score[1]


def test_hull_faces_of_a_box_cloud_are_its_six_sides():
    corners = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (0.0, 0.04)])
    g = hull_face_grasps(corners)
    assert len(g) == 12                                                     # two triangles per face
    normals = {tuple(np.round(-a).astype(int)) for a in g.approach}
    assert normals == {(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)}


def test_bad_input_is_named(box, tmp_path):
    _, frame, grasps, t = box
    cup = mg.SuctionCup()
    library = TemplateLibrary.empty(cup, SPEC)
    with pytest.raises(ValueError, match="^library: expected a library with at least one entry"):
        library.scores(t)
    library.add_success(t, grasps, cup)
    with pytest.raises(ValueError, match="^gripper: expected the library's gripper"):
        library.add_failure(t, grasps, mg.ParallelJaw.franka())
    with pytest.raises(ValueError, match="^gripper: expected the library's gripper"):
        library.rank(t, grasps, mg.ParallelJaw.franka())
    other = TemplateSpec(n=10, cell=0.01, angles=1)
    small = Templates(t.heights[:, :10, :10], t.types[:, :10, :10], t.origin, t.rotation, t.grasp, other)
    with pytest.raises(ValueError, match="^templates: expected templates of the library's spec"):
        library.scores(small)
    with pytest.raises(ValueError, match="^object_mask: "):
        extract_templates(frame, grasps, np.ones((3, 3), bool), SPEC)
    with pytest.raises(ValueError, match="^viewpoint: expected a point that sees the cloud"):
        extract_from_points(np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.1]]), [True, True], [0.0, 0.0, 0.05], grasps,
                            SPEC)                                         # one point above it, one below
    with pytest.raises(ValueError, match="^cell: expected a finite number > 0"):
        TemplateSpec(cell=0.0)
    path = tmp_path / "library.npz"
    library.save(path)
    again = TemplateLibrary.load(path)
    np.testing.assert_array_equal(again.scores(t), library.scores(t))
    (tmp_path / "bad.npz").write_bytes(b"not a library")
    with pytest.raises(ValueError, match="^path: expected a template library"):
        TemplateLibrary.load(tmp_path / "bad.npz")


def test_templates_are_logged_as_images_beside_their_candidates(box, tmp_path):
    pytest.importorskip("rerun.chunk", reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")
    from rrd_reading import read_recording

    from mjxgrasp import log
    from mjxgrasp.log.templates import template_image

    _, frame, grasps, _ = box
    t = extract_templates(frame, grasps, frame.segmentation == 0, TemplateSpec(angles=2))
    path = tmp_path / "templates.rrd"
    rec = log.recording("mjxgrasp_test_templates", path, layout=log.templates_blueprint(t))
    log.log_templates(rec, t, scores=np.arange(len(t), dtype=float))
    rec.disconnect()
    data, views = read_recording(path, with_types=False)
    assert {f"/templates/{r}_{k}" for r in (0, 1) for k in (0, 1)} <= set(data)
    image = np.asarray(data["/templates/0_0"]["Image:buffer"].as_py(), np.uint8).reshape(SPEC.n, SPEC.n, 3)
    np.testing.assert_array_equal(image, template_image(t.heights[0], t.types[0], SPEC.reach))
    surface = t.types[0] == kt.SURFACE
    assert np.all(image[surface][:, 1] > image[surface][:, 0])              # surface cells are green
    background = image[t.types[0] == kt.BACKGROUND].astype(int)
    assert np.all((background[:, 0] > background[:, 1]) & (background[:, 0] > background[:, 2]))   # red
    labels = data["/world/templates"]["Boxes3D:labels"].as_py()
    assert labels == [f"template {r}_{k}: score {2 * r + k:.3f}" for r in (0, 1) for k in (0, 1)]
    origins = {v["space_origin"] for v in views.values()}
    assert {f"/templates/{r}_{k}" for r in (0, 1) for k in (0, 1)} <= origins
