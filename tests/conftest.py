"""Shared scenes of known geometry (analytic depth) for the tests.

All single-object scenes use one 320x240 overhead camera, so every call of the suction
kernels with default settings reuses one compiled function.
"""

from __future__ import annotations

import os
import tempfile

import pytest

# derived files (CoACD pieces, cleaned YCB meshes) of the suite go to a folder of its own, not to
# the user's cache: the suite checks what a fresh machine computes
os.environ.setdefault("MJXGRASP_CACHE", tempfile.mkdtemp(prefix="mjxgrasp-test-cache-"))
# and no compiled programs written to disk by the commands the suite calls in its own process
# (writing every program costs time and a fresh folder never hits); tests/test_caches.py and the
# benchmarks' cache line check the caches in processes of their own
os.environ["MJXGRASP_COMPILE_CACHE"] = "0"

import mjxgrasp as mg
from mjxgrasp.world import synthetic as sy

TABLE = sy.Primitive("box", (0.0, 0.0, -0.01), (0.4, 0.3, 0.01), support=True)
CAMERA_HEIGHT = 0.45


def test_camera() -> mg.Camera:
    """320x240, f = 400 px, 0.45 m above the table: about 1.1 mm per pixel on the table."""
    return sy.overhead_camera(CAMERA_HEIGHT, 320, 240, 400.0)


test_camera.__test__ = False


def scene(*objects: sy.Primitive, camera: mg.Camera | None = None):
    """(frame with the support masked out by segmentation, segmentation) of objects on the table."""
    frame, seg = sy.render(camera or test_camera(), [TABLE, *objects])
    return frame.with_mask(seg >= 0), seg


@pytest.fixture(scope="session")
def box():
    """A 100 x 80 x 60 mm box, top face at z = 0.06 m."""
    return sy.Primitive("box", (0.0, 0.0, 0.03), (0.05, 0.04, 0.03))


@pytest.fixture(scope="session")
def box_scene(box):
    return scene(box)


@pytest.fixture(scope="session")
def cup():
    return mg.SuctionCup()


@pytest.fixture(scope="session")
def small_set():
    """``(scene, cup, grasps, scales, config)``: 4 suction trials of the small set, a box and a can
    on a table (:func:`mjxgrasp.bench.rollout.small_trials`); read-only."""
    from mjxgrasp.bench.rollout import small_trials

    return small_trials(4)
