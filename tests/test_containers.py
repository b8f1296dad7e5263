"""Support and container removal without segmentation (mg.support_removal) and the suction
heuristic's approach cone: what is left is the objects, on trays and bins, with objects in the
middle and against the walls."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.candidates.suction import scene_suction_grasps
from mjxgrasp.jobs.config import config_from_dict as parse_config

# inner half-widths (x) of the tray's and the bin's walls (scenes/tray.xml, scenes/bin.xml)
WALL_X = {"tray": 0.26, "bin": 0.2}


def _against_the_walls(support: str) -> mg.Scene:
    """A box touching the +x wall and a can touching the -x wall."""
    box = mg.Object.box((0.04, 0.03, 0.03), mass=0.2, name="box")
    can = mg.Object.cylinder(0.03, 0.05, mass=0.2, name="can")
    x = WALL_X[support]
    poses = np.array([[x - 0.0405, 0.0, 0.03, 1, 0, 0, 0], [-x + 0.0305, 0.02, 0.05, 1, 0, 0, 0]])
    return mg.Scene((box, can), support, poses).settled()


SCENES = {f"{support}-{layout}": (support, layout) for support in ("tray", "bin") for layout in ("pack", "walls")}


@pytest.fixture(scope="module", params=sorted(SCENES))
def rendered(request):
    """(scene, noisy 640 x 480 frame with its ground-truth segmentation) of each tray / bin layout."""
    support, layout = SCENES[request.param]
    scene = mg.Scene.packaged_food(5, seed=3, support=support) if layout == "pack" else _against_the_walls(support)
    return scene, scene.render_depth(scene.default_camera(), noise=mg.DepthNoise(), seed=1)


def _bare(frame) -> mg.DepthFrame:
    return mg.DepthFrame(frame.depth, frame.camera)


def test_walls_and_rims_go_the_objects_stay(rendered):
    """The container's walls and rims (hundreds of thousands of pixels above the support plane in
    a bin) are removed: what is kept is objects to 98%, and at least 80% of the object pixels
    are kept, 60% of every object's, even one standing against a wall (the rest: their lowest
    few millimetres and the 10 mm band at the walls)."""
    scene, frame = rendered
    objects = frame.segmentation >= 0
    removal = mg.support_removal(_bare(frame))
    kept = removal.frame.mask
    assert np.count_nonzero(kept & objects) / np.count_nonzero(kept) > 0.98
    assert np.count_nonzero(kept & objects) / np.count_nonzero(objects) > 0.8
    for i in range(len(scene.objects)):
        mine = frame.segmentation == i
        assert np.count_nonzero(kept & mine) > 0.6 * np.count_nonzero(mine), scene.objects[i].name
    plane_only = mg.support_removal(_bare(frame), containers=False).frame.mask
    walls = plane_only & ~objects                      # above the support plane but no object: walls and rims
    assert np.count_nonzero(walls) > 10_000
    assert np.count_nonzero(kept & walls) < 0.01 * np.count_nonzero(walls)
    assert removal.container_pixels > 0.9 * np.count_nonzero(walls)
    assert removal.footprint is not None and removal.footprint.shape[1] == 2


def test_a_tray_whose_floor_holds_fewer_pixels_than_the_table_around_it():
    """The camera 0.3 m higher sees more table around the tray than tray floor: the dominant
    plane is the table, 23 mm below the floor. The floor is found above it (the plane 23 mm up,
    parallel) and the walls still go: what is kept is objects to 98%."""
    scene = mg.Scene.packaged_food(5, seed=3, support="tray")
    camera = scene.default_camera()
    pose = camera.pose.copy()
    pose[2, 3] += 0.3
    frame = scene.render_depth(dataclasses.replace(camera, pose=pose), noise=mg.DepthNoise(), seed=1)
    table = mg.fit_support_plane(_bare(frame))
    removal = mg.support_removal(_bare(frame))
    assert table.offset - removal.plane.offset == pytest.approx(0.023, abs=0.002)
    kept, objects = removal.frame.mask, frame.segmentation >= 0
    assert np.count_nonzero(kept & objects) / np.count_nonzero(kept) > 0.98
    assert np.count_nonzero(kept & objects) / np.count_nonzero(objects) > 0.7


def test_an_open_table_keeps_its_objects():
    """On a table (no container) the footprint is the visible table: nothing of the objects but
    their border band is lost."""
    scene = mg.Scene.packaged_food(5, seed=3, support="table")
    frame = scene.render_depth(scene.default_camera(), noise=mg.DepthNoise(), seed=1)
    objects = frame.segmentation >= 0
    with_model = mg.remove_support(_bare(frame)).mask
    plane_only = mg.remove_support(_bare(frame), containers=False).mask
    assert np.count_nonzero(with_model & objects) >= 0.98 * np.count_nonzero(plane_only & objects)


def test_no_segmentation_candidates_lie_on_objects_within_the_approach_cone(rendered):
    """Without segmentation every suction candidate lies on an object (its pixel's ground truth)
    and approaches within 45 degrees of straight down; a 10-degree cone keeps only upright ones."""
    scene, _ = rendered
    cup = mg.SuctionCup()
    for max_tilt in (np.radians(45.0), np.radians(10.0)):
        grasps = scene_suction_grasps(scene, cup, 32, seed=1, segmentation=False, max_tilt=max_tilt)
        assert len(grasps) >= 1
        tilt = np.arccos(np.clip(-grasps.approach[:, 2], -1, 1))
        assert np.all(tilt <= max_tilt + 1e-4), np.degrees(tilt)
        frame = scene.render_depth(scene.default_camera(), noise=mg.DepthNoise(), seed=1)
        u, v = np.rint(grasps.uv).astype(int).T
        assert np.all(frame.segmentation[v, u] >= 0)


def test_the_cone_drops_steep_candidates_the_heuristic_would_give(tmp_path):
    """A wedge whose flat top slopes 35 degrees: the heuristic proposes grasps on it (a flat
    face), but not within a 20-degree cone about the table's normal, which still keeps the
    level box beside it."""
    import trimesh

    rise = 0.06 * np.tan(np.radians(35.0))
    pts = [[x, y, z] for y in (-0.04, 0.04) for x, z in ((-0.03, 0), (0.03, 0), (-0.03, 0.01), (0.03, 0.01 + rise))]
    trimesh.Trimesh(np.array(pts)).convex_hull.export(tmp_path / "wedge.obj")
    wedge = mg.Object.from_mesh(tmp_path / "wedge.obj", name="wedge", mass=0.2)
    box = mg.Object.box((0.03, 0.03, 0.02), mass=0.2, name="box")
    poses = np.array([[-0.06, 0, wedge.mesh.file_pose[2, 3], 1, 0, 0, 0], [0.06, 0, 0.02, 1, 0, 0, 0]])
    scene = mg.Scene((wedge, box), "table", poses)
    removal = mg.support_removal(_bare(scene.render_depth(scene.default_camera())))
    cup = mg.SuctionCup()

    def tilts(**cone):
        g = mg.suction_grasps(removal.frame, cup, prune=False, top_k=64, **cone).compact()
        return np.degrees(np.arccos(np.clip(-g.approach[:, 2], -1, 1)))

    free, coned = tilts(), tilts(support=removal.plane, max_tilt=np.radians(20.0))
    assert np.any(np.abs(free - 35.0) < 3.0)                      # candidates on the slope
    assert len(coned) > 0 and coned.max() <= 20.0 + 1e-3


def test_bad_container_and_cone_settings_are_refused(rendered):
    _, frame = rendered
    with pytest.raises(ValueError, match="^wall_margin: expected"):
        mg.support_removal(_bare(frame), wall_margin=-0.01)
    removal = mg.support_removal(_bare(frame))
    for bad in (0.0, 2.0, True):
        with pytest.raises(ValueError, match="^max_tilt: expected"):
            mg.suction_grasps(removal.frame, support=removal.plane, max_tilt=bad)
    with pytest.raises(ValueError, match="^supports: expected 2 SupportPlane"):
        mg.detect_suction_batch([removal.frame] * 2, supports=[removal.plane])


def test_a_job_source_without_segmentation():
    base = {"scenes": [{"seeds": [0, 1]}], "grippers": [{"kind": "suction"}]}
    config = parse_config({**base, "sources": [{"kind": "suction", "segmentation": False}]})
    assert config.sources[0].segmentation is False
    assert config.hash != parse_config({**base, "sources": [{"kind": "suction"}]}).hash
    with pytest.raises(ValueError, match=r"sources\[0\]\.segmentation: expected true or false"):
        parse_config({**base, "sources": [{"kind": "suction", "segmentation": "no"}]})
