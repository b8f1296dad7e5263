"""Plausible sizes of graspable objects: the check that catches lengths in millimetres given as metres.

Every length in mjxgrasp is in metres. A graspable object (packaged food, parts, tools) is a
few millimetres to well under a metre across; the same object in millimetres is hundreds of
"metres". :data:`MAX_EXTENT` separates the two: an object or point cloud larger than this
is refused (:func:`check_extent`) by :class:`mjxgrasp.Object` (its size), by
:meth:`mjxgrasp.Object.from_mesh` (the scaled mesh) and by :func:`mjxgrasp.decompose_boxes`
(each object's points), with the fix in the message.
"""

from __future__ import annotations

from ._checks import fail

__all__ = ["MAX_EXTENT", "check_extent"]

#: Metres: an object larger than this across is most likely in millimetres (a 2 mm part in
#: millimetres is 2 "metres"; the largest real objects for a gripper are well under 1 m).
MAX_EXTENT = 2.0


def check_extent(name: str, extent: float, what: str, fix: str, got: str = "") -> None:
    """Fail on ``name`` unless ``extent`` is at most :data:`MAX_EXTENT` (NaN fails too).

    Args:
      name: the argument to name in the error.
      extent: metres, the largest side of the thing's axis-aligned bounding box.
      what: what should be smaller, e.g. ``"'milk' (sizes are metres)"``.
      fix: how to correct it, e.g. ``"points in millimetres? multiply by 0.001"``.
      got: text put before ``"<extent> m across"`` in the message, e.g. ``"scale=1 making it "``.
    """
    if not extent <= MAX_EXTENT:
        fail(name, f"{what} at most {MAX_EXTENT:g} m across ({fix})", f"{got}{extent:.3g} m across")
