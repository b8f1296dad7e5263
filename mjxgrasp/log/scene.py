"""A scene's objects and support."""

from __future__ import annotations

import numpy as np

from .._checks import fail

from .common import SCENE, VISIBLE_GEOM_GROUPS, _check_entity, _check_rec, _rerun
from ..rotations import matrix_to_quat
from .geoms import _geom_rgba, _log_geoms, _xyzw


def object_entity(scene, i: int, entity: str = SCENE) -> str:
    """The entity path of object ``i`` of ``scene`` in :func:`log_scene`'s layout:
    ``<entity>/objects/<i>_<name>`` (the name escaped for rerun)."""
    rr = _rerun()
    entity = _check_entity("entity", entity)
    return f"{entity}/objects/{i}_{rr.escape_entity_path_part(scene.objects[i].name)}"


def log_scene(rec, scene, entity: str = SCENE, *, static: bool = True) -> dict[str, list[str]]:
    """Log a scene's geometry as rerun 3-D primitives with their poses.

    The source is the compiled MuJoCo model at rest (``scene.render_model``),
    so what is drawn is exactly what is simulated and rendered: every geom of a visible
    group (:data:`VISIBLE_GEOM_GROUPS` = 0 primitives and support, 2 visual meshes; not 3,
    the collision hulls of mesh objects) whose colour is not fully transparent, in its
    MuJoCo colour (geom rgba, or its material's).

    Logs (``<entity>`` = ``entity``):

    - ``<entity>/objects/<i>_<name>`` for object ``i`` (see :func:`object_entity`):
      ``Transform3D`` of the body pose in the world (translation m, quaternion), logged at
      the stream's current time, so that a trajectory moves the object by logging only a
      new ``Transform3D`` here (e.g. ``rr.Transform3D(translation=p, quaternion=q)`` on
      a rollout timeline). Its geoms are logged on the same entity, in the body frame.
    - ``<entity>/support``: the geoms of every other body (the table, tray or bin: what
      :attr:`DepthFrame.segmentation` calls -1), in the world frame, no transform.

    Geoms are grouped by archetype, one batch per entity, each instance with its own
    centre and rotation (rerun quaternions are x, y, z, w; MuJoCo's are w, x, y, z):

    ===========================  ====================================================
    MuJoCo geom                  rerun archetype
    ===========================  ====================================================
    box (size = half extents)    ``Boxes3D`` half_sizes = size, solid
    plane                        ``Boxes3D`` half sizes (sx, sy, 0); an infinite plane
                                 (size 0) is drawn 2 m wide
    sphere, ellipsoid            ``Ellipsoids3D`` half_sizes = (r, r, r) or size
    cylinder (radius, half h.)   ``Cylinders3D`` radii = r, lengths = 2 h, centred
    capsule (radius, half l.)    ``Capsules3D`` radii = r, lengths = 2 l (the
                                 translation is the centre of the -z cap: rerun's
                                 capsule starts at its origin)
    mesh                         ``Mesh3D`` of ``model.mesh_vert`` / ``mesh_face``
                                 placed in the entity frame (MuJoCo re-centres meshes
                                 and offsets the geom), vertex colours and normals
    ===========================  ====================================================

    Height fields and SDF geoms are not drawn (a warning says so).

    Args:
      rec: a ``rerun.RecordingStream``.
      scene: a :class:`mjxgrasp.world.scene.Scene`.
      entity: the scene's root entity (default ``"world/scene"``).
      static: log the geometry (not the transforms) as static data, shown on every
        timeline; pass False to log it at the current time, e.g. to put several scenes
        on one timeline.

    Returns:
      {entity path: [archetype names]} of what was logged (objects without a visible geom
      get their transform and an empty list).
    """
    rr = _check_rec(rec)
    from ..world.scene import Scene

    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.world.scene.Scene", type(scene).__name__)
    entity = _check_entity("entity", entity)
    model, data = scene.render_model
    body_object = {model.body(f"object{i}_{o.name}").id: i for i, o in enumerate(scene.objects)}
    per_object: dict[int, list] = {i: [] for i in range(len(scene.objects))}
    support = []
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GEOM_GROUPS or _geom_rgba(model, g)[3] <= 0:
            continue
        body = int(model.geom_bodyid[g])
        if body in body_object:   # body frame: MuJoCo's compiled geom pose relative to its body
            per_object[body_object[body]].append((g, np.asarray(model.geom_pos[g], np.float64),
                                                  np.asarray(model.geom_quat[g], np.float64)))
        else:                     # world frame
            support.append((g, np.asarray(data.geom_xpos[g], np.float64), matrix_to_quat(data.geom_xmat[g])))
    out = {}
    for body, i in body_object.items():
        path = object_entity(scene, i, entity)
        rec.log(path, rr.Transform3D(translation=data.xpos[body].astype(np.float32),
                                     quaternion=rr.Quaternion(xyzw=_xyzw(data.xquat[body])[0])))
        out[path] = _log_geoms(rr, rec, path, model, per_object[i], static)
    out[f"{entity}/support"] = _log_geoms(rr, rec, f"{entity}/support", model, support, static)
    return out
