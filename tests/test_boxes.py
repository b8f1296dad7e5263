"""Minimum-volume boxes and box decomposition (kernels.boxes, mg.decompose_boxes)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

import mjxgrasp as mg
from mjxgrasp.candidates.boxes import extrude_to_support
from mjxgrasp.kernels import boxes as kb

N = 2048          # points per set: one compiled shape for most tests


def _rotation(seed: int) -> np.ndarray:
    return trimesh.transformations.random_rotation_matrix(np.random.default_rng(seed).random(3))[:3, :3]


def parts_points(parts, n: int = N, seed: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Surface points of a shape made of primitives, and each part's own points.

    ``parts``: ("box", size (3,), centre (3,)) or ("cylinder", (radius, height), centre); the
    points are sampled from each part's surface in proportion to its area.
    """
    meshes = []
    for kind, size, centre in parts:
        m = trimesh.creation.box(size) if kind == "box" else trimesh.creation.cylinder(*size)
        m.apply_translation(centre)
        meshes.append(m)
    areas = np.array([m.area for m in meshes])
    counts = np.floor(n * areas / areas.sum()).astype(int)
    counts[0] += n - counts.sum()
    own = [np.asarray(m.sample(int(c), seed=seed + i), np.float32) for i, (m, c) in enumerate(zip(meshes, counts))]
    return np.concatenate(own), own


def mvbb(points):
    p = jnp.asarray(points, jnp.float32)
    return kb.min_volume_box(p, jnp.ones(len(points), bool))


def volume(box) -> float:
    return float(np.prod(2 * np.asarray(box.half_extents, np.float64)))


def inside(points, centre, rotation, half, tol=1e-5) -> np.ndarray:
    local = (np.asarray(points) - np.asarray(centre)) @ np.asarray(rotation)
    return np.all(np.abs(local) <= np.asarray(half) + tol, axis=-1)


def _mesh_cases():
    rng = np.random.default_rng(3)
    yield "random cuboid", rng.uniform(-1, 1, (N, 3)) * [0.1, 0.05, 0.02] @ _rotation(1).T
    yield "gaussian", rng.normal(size=(N, 3)) * [0.05, 0.03, 0.01] @ _rotation(2).T
    yield "anisotropic uniform", rng.uniform(-1, 1, (N, 3)) * [0.2, 0.01, 0.08] @ _rotation(3).T
    meshes = {"cylinder": trimesh.creation.cylinder(0.03, 0.12), "capsule": trimesh.creation.capsule(0.1, 0.02),
              "icosphere": trimesh.creation.icosphere(3, 0.05), "torus": trimesh.creation.torus(0.05, 0.01),
              "cone": trimesh.creation.cone(0.04, 0.1), "box": trimesh.creation.box((0.1, 0.05, 0.02))}
    for k, (name, m) in enumerate(meshes.items()):
        m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        yield name, np.asarray(m.sample(N, seed=k))


@pytest.mark.parametrize("name, points", list(_mesh_cases()), ids=lambda x: x if isinstance(x, str) else "")
def test_min_volume_box_within_2_percent_of_trimesh_and_contains_the_hull(name, points):
    points = np.asarray(points, np.float32)
    box = mvbb(points)
    _, extents = trimesh.bounds.oriented_bounds(points.astype(np.float64))
    assert volume(box) <= 1.02 * np.prod(extents), name
    assert np.all(inside(points, box.centre, box.rotation, box.half_extents)), name
    assert volume(box) >= ConvexHull(points).volume * (1 - 1e-4), name
    rot = np.asarray(box.rotation)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-5)
    assert np.linalg.det(rot) > 0.999 and np.all(np.diff(np.asarray(box.half_extents)) <= 0)


def test_random_clouds_larger_than_the_support_subset_stay_within_2_percent_of_trimesh():
    """Clouds of more than 2 x N_SUPPORT_DIRS points are searched on their support subset, then
    polished over all points: without the polish 3 of these 16 were 2.4-4.9% above trimesh."""
    assert N > 2 * kb.N_SUPPORT_DIRS
    ratios = []
    for seed in range(16):
        rng = np.random.default_rng(seed)
        points = (rng.normal(size=(N, 3)) * [0.1, 0.05, 0.015]) @ _rotation(100 + seed).T
        _, extents = trimesh.bounds.oriented_bounds(points)
        box = mvbb(points)
        assert np.all(inside(points.astype(np.float32), box.centre, box.rotation, box.half_extents))
        ratios.append(volume(box) / np.prod(extents))
    assert max(ratios) <= 1.02, np.round(ratios, 4)

def test_rotated_cuboid_gives_one_box_that_matches_it():
    size = np.array([0.12, 0.07, 0.03])
    rot = _rotation(7)
    centre = np.array([0.3, -0.1, 0.05])
    m = trimesh.creation.box(size)
    points = np.asarray(m.sample(N, seed=0)) @ rot.T + centre
    boxes = mg.decompose_boxes(points)
    assert boxes.counts.tolist() == [1]
    np.testing.assert_allclose(2 * boxes.half_extents[0, 0], size, atol=5e-4)
    np.testing.assert_allclose(boxes.centres[0, 0], centre, atol=5e-4)
    assert np.all(np.abs(np.abs(boxes.rotations[0, 0].T @ rot).max(axis=1) - 1) < 1e-3)   # same axes
    assert np.all(boxes.membership[0, :N] == 0) and np.all(boxes.membership[0, N:] == -1)


SHAPES = {
    "L": [("box", (0.20, 0.04, 0.04), (0.0, 0.0, 0.0)), ("box", (0.04, 0.12, 0.04), (0.08, 0.08, 0.0))],
    "T": [("box", (0.20, 0.04, 0.04), (0.0, 0.0, 0.0)), ("box", (0.04, 0.04, 0.15), (0.0, 0.0, -0.095))],
    "hammer": [("cylinder", (0.015, 0.25), (0.0, 0.0, 0.0)), ("box", (0.10, 0.03, 0.03), (0.0, 0.0, 0.14))],
}


def _covers_parts(boxes, o: int, own: list[np.ndarray], parts, grow: float = 0.0) -> None:
    """Each part has its own box (a different one per part) that holds >= 75% of the part's
    points and is at most 1.5x the part's bounding volume, its sizes grown by ``grow`` metres
    (where parts meet, the shared corner goes to one of them)."""
    valid = np.flatnonzero(boxes.valid[o])
    best = []
    for (kind, size, _), pts in zip(parts, own):
        dims = np.array(size, float) if kind == "box" else np.array([2 * size[0], 2 * size[0], size[1]])
        own_volume = np.prod(dims + grow)
        share = [np.mean(inside(pts, boxes.centres[o, b], boxes.rotations[o, b], boxes.half_extents[o, b], 1e-4))
                 for b in valid]
        b = int(valid[np.argmax(share)])
        assert max(share) >= 0.75 and boxes.volumes[o, b] <= 1.5 * own_volume, (kind, size, share)
        best.append(b)
    assert len(set(best)) == len(parts)


@pytest.fixture(scope="module")
def shape_boxes():
    """The three composite shapes, decomposed in one batched call, rotated and moved."""
    sets, owns = [], []
    for k, parts in enumerate(SHAPES.values()):
        rot, shift = _rotation(10 + k), np.array([0.1 * k, 0.2, 0.3])
        pts, own = parts_points(parts, seed=k)
        sets.append(pts @ rot.T + shift)
        owns.append([p @ rot.T + shift for p in own])
    return mg.decompose_boxes(sets), owns


@pytest.mark.parametrize("k, name", list(enumerate(SHAPES)))
def test_composite_shapes_give_2_to_3_boxes_covering_their_parts(shape_boxes, k, name):
    boxes, owns = shape_boxes
    assert 2 <= boxes.counts[k] <= 3, name
    pts = boxes.points[k][boxes.membership[k] >= 0]
    held = boxes.contains(pts, 1e-5)[k].any(axis=0)
    assert held.all()                                           # every point is in (at least) its box
    _covers_parts(boxes, k, owns[k], SHAPES[name])


def _seen_from(mesh, viewpoint, n: int = N, seed: int = 1, oversample: int = 6) -> np.ndarray:
    """n surface points of ``mesh`` whose faces look towards ``viewpoint`` (one camera, no
    shadows), the first of ``oversample * n`` samples."""
    pts, face = trimesh.sample.sample_surface(mesh, oversample * n, seed=seed)
    seen = np.einsum("ij,ij->i", mesh.face_normals[face], np.asarray(viewpoint) - pts) > 0
    return np.asarray(pts[seen][:n])


def test_noise_and_a_single_view_still_give_the_box():
    size = np.array([0.10, 0.06, 0.04])
    seen = _seen_from(trimesh.creation.box(size), (0.4, -0.5, 0.6), oversample=3)   # the +x, -y and +z faces
    pts = seen + np.random.default_rng(0).normal(0, 0.001, (N, 3))
    boxes = mg.decompose_boxes(pts)
    assert boxes.counts.tolist() == [1]
    np.testing.assert_allclose(2 * boxes.half_extents[0, 0], size, atol=0.006)


@pytest.mark.parametrize("viewpoint, faces", [((0.0, -0.3, 0.4), ((0.10, 0.06), (0.10, 0.04))),
                                              ((0.4, -0.5, 0.0), ((0.10, 0.04), (0.06, 0.04)))])
def test_two_faces_seen_by_one_camera_give_two_flat_boxes(viewpoint, faces):
    """Tight fits tie a frame diagonal to both faces with the aligned one and cut the faces
    into 5-6 strips; fits with the resolution's growth take the aligned one."""
    boxes = mg.decompose_boxes(_seen_from(trimesh.creation.box((0.10, 0.06, 0.04)), viewpoint))
    assert boxes.counts.tolist() == [2]
    sizes = 2 * boxes.half_extents[0, :2]
    assert np.all(sizes[:, 2] < 1e-3)                                # flat
    found = sorted(tuple(np.round(s[:2], 2)) for s in sizes)
    assert found == sorted(faces)


def test_noisy_l_shape_still_splits_into_its_parts():
    parts = SHAPES["L"]
    pts, own = parts_points(parts, seed=5)
    noise = np.random.default_rng(1).normal(0, 0.001, pts.shape)
    boxes = mg.decompose_boxes(pts + noise)
    assert 2 <= boxes.counts[0] <= 3
    _covers_parts(boxes, 0, own, parts, grow=0.006)          # the noise-free parts; boxes hold +-3 sigma


def test_batched_equals_looped():
    sets = [parts_points(p, seed=k)[0] for k, p in enumerate(SHAPES.values())]
    mask = jnp.ones((len(sets), N), bool)
    batched = kb.decompose_batch(jnp.asarray(np.stack(sets)), mask)
    for k, p in enumerate(sets):
        one = kb.decompose(jnp.asarray(p), mask[k])
        assert int(one.count) == int(batched.count[k])
        np.testing.assert_array_equal(np.asarray(one.membership), np.asarray(batched.membership[k]))
        for a, b in zip(one.boxes[:3], batched.boxes[:3]):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b[k]), atol=1e-5)


def test_padding_points_do_not_change_the_boxes():
    pts, _ = parts_points(SHAPES["T"], n=N // 2, seed=2)
    padded = np.concatenate([pts, np.full((N // 2, 3), 1e3, np.float32)])     # far-away junk, masked out
    mask = np.arange(N) < N // 2
    boxes = mg.decompose_boxes(padded, mask=mask)
    same = mg.decompose_boxes(pts)
    assert boxes.counts.tolist() == same.counts.tolist()
    np.testing.assert_allclose(np.sort(boxes.volumes[0]), np.sort(same.volumes[0]), rtol=1e-4)
    assert np.all(np.abs(boxes.centres) < 1.0)


def test_gain_and_max_boxes_bound_the_splits():
    pts, _ = parts_points(SHAPES["L"], seed=0)
    assert mg.decompose_boxes(pts, max_boxes=1).counts.tolist() == [1]
    assert mg.decompose_boxes(pts, gain=0.99).counts.tolist() == [1]            # no split gains 99%
    big = mg.decompose_boxes(pts, min_points=N).counts.tolist()
    assert big == [1]                                                           # no cut leaves N on each side


def test_coplanar_points_give_a_flat_box_and_collinear_a_segment():
    rng = np.random.default_rng(0)
    rot = _rotation(4)
    plane = np.c_[rng.uniform(-0.05, 0.05, (500, 1)), rng.uniform(-0.02, 0.02, (500, 1)), np.zeros((500, 1))]
    boxes = mg.decompose_boxes(plane @ rot.T)
    half = boxes.half_extents[0, 0]
    assert np.all(np.isfinite(boxes.centres)) and np.all(np.isfinite(boxes.rotations))
    assert half[2] < 1e-5 and abs(2 * half[0] - 0.1) < 2e-3 and abs(2 * half[1] - 0.04) < 2e-3
    np.testing.assert_allclose(np.abs(boxes.rotations[0, 0][:, 2] @ rot[:, 2]), 1.0, atol=1e-4)   # normal
    line = np.outer(rng.uniform(-0.1, 0.1, 300), rot[:, 0])
    seg = mg.decompose_boxes(line)
    assert np.all(np.isfinite(seg.half_extents)) and np.all(seg.half_extents[0, 0, 1:] < 1e-5)
    assert abs(2 * seg.half_extents[0, 0, 0] - np.ptp(line @ rot[:, 0])) < 1e-4


@pytest.mark.parametrize("points, message", [
    (np.zeros((3, 3)), "at least 4 points"),
    (np.ones((10, 3)), "not all identical"),
    (np.r_[np.random.default_rng(0).random((9, 3)), [[np.nan, 0, 0]]], "1 points with NaN"),
    (np.zeros((10, 2)), r"\(N, 3\)"),
    (np.zeros((2, 3, 4, 3)), "an \\(N, 3\\) array"),
    ([], "non-empty list"),
])
def test_degenerate_inputs_raise_naming_the_argument(points, message):
    with pytest.raises(ValueError, match=f"points.*{message}"):
        mg.decompose_boxes(points)


def test_bad_settings_raise_naming_the_argument():
    pts = np.random.default_rng(0).random((20, 3))
    for kwargs, name in [(dict(gain=1.0), "gain"), (dict(gain=-0.1), "gain"), (dict(min_points=0), "min_points"),
                         (dict(max_boxes=0), "max_boxes"), (dict(resolution=-1.0), "resolution"),
                         (dict(frame="robot"), "frame"), (dict(mask=np.ones(5, bool)), "mask"),
                         (dict(labels=[1, 2]), "labels"), (dict(min_points=-1), "min_points"),
                         (dict(min_points=2.5), "min_points"), (dict(max_boxes=True), "max_boxes")]:
        with pytest.raises(ValueError, match=f"^{name}: expected"):
            mg.decompose_boxes(pts, **kwargs)
    with pytest.raises(ValueError, match=r"^min_points: expected an integer >= 1, got -1"):
        mg.decompose_boxes(pts, min_points=-1)
    with pytest.raises(ValueError, match=r"points\[1\]: expected at least 4"):
        mg.decompose_boxes([pts, pts[:2]])


def test_a_list_of_points_is_one_set_and_a_huge_min_points_means_no_cut():
    points, _ = parts_points(SHAPES["L"], n=600, seed=0)
    as_array = mg.decompose_boxes(points)
    as_list = mg.decompose_boxes(points.tolist())
    assert as_list.n_objects == 1 and as_array.counts.tolist() == as_list.counts.tolist() == [2]
    np.testing.assert_allclose(as_list.half_extents, as_array.half_extents, atol=1e-6)
    assert mg.decompose_boxes(points, min_points=10 ** 12).counts.tolist() == [1]

def test_list_of_objects_keeps_labels_and_order():
    a, _ = parts_points(SHAPES["L"], n=600, seed=0)
    b = np.random.default_rng(1).uniform(-1, 1, (300, 3)) * [0.05, 0.02, 0.01] + [1.0, 0, 0]
    boxes = mg.decompose_boxes([a, b], labels=[7, 3])
    assert boxes.labels.tolist() == [7, 3] and boxes.n_objects == 2
    assert boxes.counts[1] == 1 and np.allclose(boxes.centres[1, 0], [1.0, 0, 0], atol=0.01)
    assert (boxes.membership[1] >= 0).sum() == 300
    records = boxes.to_records()
    assert [r["object"] for r in records].count(3) == 1 and sum(r["points"] for r in records) == 900


def test_extrusion_fills_the_volume_under_a_seen_top():
    top = np.c_[np.random.default_rng(0).uniform(-0.03, 0.03, (400, 2)), np.full(400, 0.05)]
    filled = extrude_to_support(top, [0.0, 0.0, 1.0, 0.0], levels=4)
    assert filled.shape == (2000, 3) and np.isclose(filled[:, 2].min(), 0.0)
    assert np.sum(np.isclose(filled[:, 2], 0.0)) == 400                      # the shadow
    gaps = np.diff(np.sort(filled[:, 2]))
    assert gaps.max() < 0.001                                                # no empty layer between
    boxes = mg.decompose_boxes(filled)
    assert boxes.counts.tolist() == [1] and abs(2 * boxes.half_extents[0, 0].min() - 0.05) < 1e-3
    with pytest.raises(ValueError, match="^levels: expected"):
        extrude_to_support(top, [0.0, 0.0, 1.0, 0.0], levels=0)


def test_many_objects_run_in_chunks_like_one_by_one():
    from mjxgrasp.candidates import boxes as mb

    rng = np.random.default_rng(4)
    sets = [rng.uniform(-1, 1, (200, 3)) * rng.uniform(0.01, 0.1, 3) + [0.3 * k, 0, 0] for k in range(mb.OBJECT_CHUNK + 2)]
    many = mg.decompose_boxes(sets)
    assert many.n_objects == len(sets) and many.counts.min() >= 1
    last = mg.decompose_boxes(sets[-2:])
    np.testing.assert_allclose(many.centres[-2:], last.centres, atol=1e-6)
    np.testing.assert_allclose(many.half_extents[-2:], last.half_extents, atol=1e-6)
