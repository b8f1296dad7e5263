"""Logging to rerun, by subject: depth frames, quality maps, candidates and segmentation
(:mod:`.frames`), scenes (:mod:`.scene`, their MuJoCo geoms in :mod:`.geoms`), trials and their
outcomes (:mod:`.trials`), boxes (:mod:`.boxes`), a dataset's review (:mod:`.review`), shape
templates of the rankers (:mod:`.templates`); the blueprint and recordings in :mod:`.common`.

This is the only package of mjxgrasp that talks to rerun. ``rerun`` is imported inside
the functions that need it, so ``import mjxgrasp`` and the GPU paths work where the
rerun SDK is not installed; calling a logging function there raises an
:class:`ImportError` that says to ``pip install rerun-sdk``. Written against
rerun-sdk 0.41.

Entity layout (``camera`` = ``"world/camera"`` by default)::

    world                    ViewCoordinates RIGHT_HAND_Z_UP (static, set by recording())
    world/camera             Transform3D: camera-to-world pose (identity without a pose)
    world/camera/points      Points3D: observed pixels, camera frame, metres
    world/camera/image       Pinhole: intrinsics, camera_xyz = RDF (x right, y down, z forward)
    world/camera/image/depth DepthImage: (H, W) float32 metres (meter = 1.0)
    world/camera/image/quality  Image: (H, W, 3) uint8 viridis heat map of the quality map
    world/camera/image/grasps   Points2D: grasp pixels (u, v), coloured and labelled by rank
    world/camera/image/segmentation  SegmentationImage: (H, W) uint16 class ids = segmentation
                             + 2 (0 nothing, 1 support, 2 + i object i), with its AnnotationContext
    world/grasps             Arrows3D: world-frame grasps
    world/camera/grasps      Arrows3D: camera-frame grasps (camera without a pose)
    world/scene/objects/<i>_<name>  Transform3D: body pose of object i (the only thing a
                             trajectory needs to update); Boxes3D / Ellipsoids3D / Cylinders3D /
                             Capsules3D / Mesh3D: its visible geoms in the body frame
    world/scene/support      the same archetypes: the support's geoms (table, tray, bin), world frame
    world/trials/<i>/...     trial i (GraspSet row) of log_trials, on its own timeline trial_<i>:
                             objects/<j>_<name>, support (as world/scene), gripper/<body>, tcp,
                             contacts, forces, plots/object_height, plots/grip_force,
                             plots/seal_gap + plots/lip_tolerance (cups), plots/phase, phase, label
                             (see log_trials; trials_blueprint lays them out)
    world/units/<unit id>/...  a dataset's review recording: each unit's scene and candidates
                             coloured by outcome (mjxgrasp.log.review)
    overview/<plot>/...      its overview bar charts, their categories and PNGs
    templates/<row>_<k>      Image: a candidate's shape template k (mjxgrasp.log.templates)
    world/templates          Boxes3D: the templates' raster squares at their frames

The pinhole sits on its own child entity ``<camera>/image`` because rerun treats the
pinhole entity and everything below it as 2-D image space: 3-D data (the point cloud,
camera-frame grasps) goes beside it, under ``<camera>``, where the camera pose places
it in the world.

Everything is logged at the stream's current time; set it with e.g.
``rec.set_time("frame", sequence=i)`` to put several frames on a timeline. The one
exception is the scene geometry of :func:`log_scene`, static by default (it never
changes; its body transforms are logged at the current time). :func:`log_trials` puts
each trial on a timeline of its own (simulated time).

Colormap: scores and qualities are coloured with viridis (dark purple = low, yellow =
high), evaluated with the degree-6 polynomial fit of matplotlib's viridis by Matt Zucker
(CC0; within 5/255 of matplotlib's table); see :func:`viridis`.
"""

from __future__ import annotations

from .common import SEGMENTATION_OFFSET, VISIBLE_GEOM_GROUPS, blueprint, recording, saved_recording, scene_views, viridis
from .frames import log_depth_frame, log_grasps, log_quality, log_segmentation, log_suction
from .scene import log_scene, object_entity
from .trials import FORCE_SCALE, log_outcomes, log_trials, trials_blueprint
from .boxes import log_box_grasps, log_boxes
from .templates import log_templates, template_image, templates_blueprint

__all__ = ["viridis", "blueprint", "scene_views", "trials_blueprint", "recording", "saved_recording", "log_depth_frame", "log_quality", "log_grasps",
           "log_suction", "log_scene", "log_segmentation", "log_trials", "log_outcomes", "log_boxes",
           "log_box_grasps", "log_templates", "template_image", "templates_blueprint", "object_entity", "SEGMENTATION_OFFSET", "VISIBLE_GEOM_GROUPS", "FORCE_SCALE"]
