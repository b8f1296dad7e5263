"""Box decompositions and box-face grasps."""

from __future__ import annotations

import numpy as np

from .._checks import fail, positive_number

from ..grasps import GraspSet

from .common import CAMERA, _check_entity, _check_rec, viridis
from ..rotations import matrix_to_quat
from .geoms import _xyzw


def _box_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours for box indices (golden-ratio hues)."""
    import colorsys

    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb((0.61803 * i) % 1.0, 0.65, 0.95)]
                     for i in range(n)], np.uint8).reshape(-1, 3)


def _frame_entity(entity: str | None, frame: str, name: str, camera_entity: str) -> str:
    """``entity``, or by default ``world/<name>`` for world-frame data and ``<camera>/<name>``
    for camera-frame data (drawn in the camera's frame)."""
    if entity is None:
        entity = f"world/{name}" if frame == "world" else f"{_check_entity('camera_entity', camera_entity)}/{name}"
    return _check_entity("entity", entity)


def log_boxes(rec, boxes, entity: str | None = None, *, camera_entity: str = CAMERA) -> None:
    """Log a :class:`mjxgrasp.BoxSet`: each object's boxes and its points coloured by box.

    Logs, for every object (``<entity>/object_<label>``; default entity ``world/boxes``, or
    ``<camera_entity>/boxes`` for a BoxSet in the camera frame):

    - ``.../boxes``: ``Boxes3D`` of its valid boxes (centres, half-sizes, orientations as
      quaternions; metres in the BoxSet's frame), labelled ``"box j"``, colour of box j;
    - ``.../points``: ``Points3D`` of its points, each in the colour of its box.
    """
    from ..candidates.boxes import BoxSet

    rr = _check_rec(rec)
    if not isinstance(boxes, BoxSet):
        fail("boxes", "an mjxgrasp.BoxSet", type(boxes).__name__)
    base = _frame_entity(entity, boxes.frame, "boxes", camera_entity)
    colors = _box_colors(boxes.valid.shape[1])
    for o in range(boxes.n_objects):
        path = f"{base}/object_{boxes.labels[o]}"
        rows = np.flatnonzero(boxes.valid[o])
        quats = np.concatenate([_xyzw(matrix_to_quat(boxes.rotations[o, b])) for b in rows]) if len(rows) else np.zeros((0, 4))
        rec.log(f"{path}/boxes", rr.Boxes3D(centers=boxes.centres[o, rows], half_sizes=boxes.half_extents[o, rows],
                                            quaternions=quats, colors=colors[rows], labels=[f"box {b}" for b in rows]))
        member = boxes.membership[o]
        kept = member >= 0
        rec.log(f"{path}/points", rr.Points3D(boxes.points[o, kept], colors=colors[member[kept]], radii=0.001))


def log_box_grasps(rec, grasps: GraspSet, entity: str | None = None, *, length: float = 0.04,
                   camera_entity: str = CAMERA) -> None:
    """Log ranked grasp hypotheses as gripper frames coloured by rank (viridis: best yellow, last purple).

    Default entity: ``world/box_grasps``, or ``<camera_entity>/box_grasps`` for camera-frame grasps.

    ``<entity>/approach``: ``Arrows3D`` along each valid grasp's approach ending at its TCP
    (``length`` metres), labelled ``"rank i"``; ``<entity>/closing``: ``LineStrips3D`` of
    ``length`` metres through the TCP along the closing direction (the frame's x), same colour.
    Ranks follow the score (best first).
    """
    rr = _check_rec(rec)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    length = positive_number("length", length)
    base = _frame_entity(entity, grasps.frame, "box_grasps", camera_entity)
    g = grasps.compact()
    n = len(g)
    colors = viridis(1.0 - np.arange(n) / max(n - 1, 1)).reshape(-1, 3)
    vectors = (length * g.approach).astype(np.float32).reshape(-1, 3)
    rec.log(f"{base}/approach", rr.Arrows3D(vectors=vectors, origins=(g.position - vectors).reshape(-1, 3),
                                            colors=colors, labels=[f"rank {i}" for i in range(n)]))
    half = 0.5 * length * g.rotation[:, :, 0]
    strips = np.stack([g.position - half, g.position + half], axis=1).astype(np.float32)
    rec.log(f"{base}/closing", rr.LineStrips3D(list(strips), colors=colors))
