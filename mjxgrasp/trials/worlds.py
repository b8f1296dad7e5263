"""Scenes of one structure as the worlds of one MuJoCo Warp model: per-world meshes, frames, masses.

MuJoCo Warp gives a model field a leading world axis wherever its array spec allows one
(``*`` as the first dimension in ``mujoco_warp``'s ``types.Model``): geom sizes and frames,
body masses, inertias and inertial frames, initial positions, and ``geom_dataid``, the mesh
each geom uses ("per-world meshes", mujoco_warp pull requests 1009 and 1191). MJX does not pass
a batched ``geom_dataid`` through (it is a static field of ``mjx.Model``, google-deepmind/mujoco
issue 3258), so the world engine (:mod:`mjxgrasp.trials.worlds_engine`) calls MuJoCo Warp
directly.

A :class:`WorldSet` is several scenes whose trial models (:func:`mjxgrasp.trials.model.prepared_model`,
same gripper and trial) have the same *structure* (:func:`structure_key`): every array of the
compiled model that MuJoCo Warp cannot batch is equal, apart from those it does not read in a
step (names, MuJoCo C's bounding-volume hierarchies, ``geom_sameframe``, ``dof_M0``) and the
mesh arrays, which the set replaces by one list holding every scene's meshes. In practice: the
same number of objects, each with the same geom types (a box stays a box, a mesh object keeps
its number of convex pieces, and MuJoCo finds its inertia aligned with its axes or not), on the
same support. :func:`group_by_structure` splits a list of scenes into such sets, each scene's
objects taken in a canonical order (:func:`canonical`: by kind), so that trays of the same kinds
of products drawn in other orders share one.

The set's model is the first scene's trial model with the meshes of the other scenes added to
its assets (a mesh whose MJCF matches one already there is stored once: scenes drawn from one
object set share them). Per world, every batchable field whose values differ between the
scenes' own compiled models is taken from that scene's model (MuJoCo's compiler computed it:
each mesh in its principal frame, the geom's pose and size, the body's inertia and inverse
weights), and ``geom_dataid`` points each mesh geom at that scene's mesh in the shared list. A
world thus steps as its scene's own model does. ``dof_length`` (the sleep test's weights,
which MuJoCo Warp does not batch) is the first scene's.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import threading
import weakref
import xml.etree.ElementTree as ET
from functools import lru_cache

import numpy as np

from .._checks import fail
from ..world.scene import Scene
from .model import GRIPPER_NAME, TrialLayout, merged_document, prepare, prepared_model
from .protocol import TrialConfig

__all__ = ["WorldSet", "batchable_fields", "canonical", "checked_scenes", "forget_trial_models", "group_by_structure",
           "scene_structure", "structure_key"]

#: Compiled-model arrays that MuJoCo Warp's step does not read, left out of the structure test.
_UNREAD = ("name_", "names", "bvh_", "mesh_", "oct_", "text_", "paths")
_UNREAD_FIELDS = frozenset({"geom_sameframe", "body_sameframe", "dof_M0", "dof_length", "body_bvhadr",
                            "body_bvhnum", "geom_dataid"})
_SIZES = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsite", "nmocap", "neq", "ntendon", "nsensor")


@lru_cache(maxsize=1)
def batchable_fields() -> frozenset[str]:
    """The MuJoCo Warp ``Model`` fields that take a leading world axis (their spec starts with ``*``)."""
    from mujoco.mjx.third_party.mujoco_warp._src import types, warp_util

    return frozenset(f.name for f in dataclasses.fields(types.Model)
                     if warp_util.is_array_spec(f.type) and tuple(getattr(f.type, "shape", ()))[:1] == ("*",))


def _unread(name: str) -> bool:
    return name in _UNREAD_FIELDS or name.startswith(_UNREAD)


def _arrays(model):
    """(name, array) of every array field of a compiled ``mujoco.MjModel``, sorted by name."""
    for name in sorted(dir(model)):
        if not name.startswith("_"):
            value = getattr(model, name, None)
            if isinstance(value, np.ndarray):
                yield name, value


def structure_key(model) -> str:
    """A digest of what must be equal for two trial models to be worlds of one MuJoCo Warp model:
    their sizes and every array that MuJoCo Warp neither batches nor skips (module docstring)."""
    batchable = batchable_fields()
    digest = hashlib.sha256(repr([getattr(model, n) for n in _SIZES]).encode())
    for name, value in _arrays(model):
        if name not in batchable and not _unread(name):
            digest.update(name.encode() + repr(value.shape).encode() + np.ascontiguousarray(value).tobytes())
    return digest.hexdigest()[:16]


def _object_kind(obj) -> tuple:
    """What an object's collision geoms are, for the canonical order: its shape, and a mesh's
    number of convex pieces."""
    return (obj.shape, len(obj.mesh.hulls) if obj.mesh is not None else 0)


_CANONICAL: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()   # Scene -> (reordered copy or None, order)


def canonical(scene: Scene) -> tuple[Scene, np.ndarray]:
    """The scene with its objects in the canonical order (free objects before fixed ones, each
    sorted by :func:`_object_kind`, ties in the scene's order) and ``order`` (n,): canonical
    object k is the scene's object ``order[k]``; made once per Scene while it lives (its MJCF, a
    world set's key, then made once too).
    Trays of the same kinds of objects in other orders then have one structure; the physics is
    the same scene's (the same objects at the same poses; MuJoCo's bodies in another order)."""
    if scene not in _CANONICAL:              # kept as long as the scene lives: never a reference to it
        kind = [(fixed, _object_kind(obj)) for fixed, obj in zip(scene.fixed, scene.objects)]
        order = np.array(sorted(range(len(kind)), key=kind.__getitem__), np.int64)
        _CANONICAL[scene] = (None if np.array_equal(order, np.arange(len(order))) else scene.reordered(order), order)
    reordered, order = _CANONICAL[scene]
    return (scene if reordered is None else reordered), order


#: Bytes of compiled scene trial models :func:`_trial_model` keeps (their ``nbuffer``): about a
#: tray of six primitives is 0.08 MB, one of four 20,000-triangle meshes about 37 MB.
TRIAL_MODEL_BYTES = 1 << 30
_TRIAL_MODELS: dict = {}    # (MJCF digest, gripper, config) -> (prepared model, names, structure key), oldest use first
_TRIAL_MODELS_LOCK = threading.Lock()
_KEPT_BYTES = [0]           # their nbuffer, in all


def _trial_model(scene: Scene, gripper, config: TrialConfig) -> tuple:
    """(prepared trial model, names, :func:`structure_key`) of a scene, compiled once and kept
    while the kept models' bytes stay under :data:`TRIAL_MODEL_BYTES` (the least recently used
    dropped first; a dropped one is compiled again when asked for): grouping a job's scenes and
    building their world sets compile each scene once. The model is shared: read it, never
    change it. Thread-safe."""
    key = (scene.mjcf_digest, gripper, config)
    with _TRIAL_MODELS_LOCK:
        kept = _TRIAL_MODELS.pop(key, None)
        if kept is not None:
            _TRIAL_MODELS[key] = kept                # the most recently used last
    if kept is None:
        model, names = prepared_model(scene, gripper, config)
        kept = (model, names, structure_key(model))
        with _TRIAL_MODELS_LOCK:
            if key not in _TRIAL_MODELS:             # another thread may have compiled it meanwhile
                _TRIAL_MODELS[key] = kept
                _KEPT_BYTES[0] += model.nbuffer
            while _KEPT_BYTES[0] > TRIAL_MODEL_BYTES and len(_TRIAL_MODELS) > 1:
                _KEPT_BYTES[0] -= _TRIAL_MODELS.pop(next(iter(_TRIAL_MODELS)))[0].nbuffer
    return kept


def forget_trial_models() -> None:
    """Drop the scene trial models :func:`_trial_model` keeps."""
    with _TRIAL_MODELS_LOCK:
        _TRIAL_MODELS.clear()
        _KEPT_BYTES[0] = 0


def scene_structure(scene: Scene, gripper, config: TrialConfig) -> str:
    """The :func:`structure_key` of the scene's trial model with its objects in the canonical order
    (:func:`canonical`), the model compiled once and kept (:data:`TRIAL_MODEL_BYTES`): a
    job's preparing thread calls it for each scene it makes, so that grouping them and building
    their world sets on the device's thread find the models compiled."""
    return _trial_model(canonical(scene)[0], gripper, config)[2]


def group_by_structure(scenes, gripper, config: TrialConfig) -> list[list[int]]:
    """Indices of ``scenes`` grouped by the structure of their trial models (:func:`scene_structure`),
    each group in the scenes' order, the groups in the order of their first scene."""
    groups: dict[str, list[int]] = {}
    for i, scene in enumerate(scenes):
        groups.setdefault(scene_structure(scene, gripper, config), []).append(i)
    return list(groups.values())


def checked_scenes(scenes) -> tuple:
    """``scenes`` as a tuple, checked to be a non-empty sequence of :class:`mjxgrasp.Scene` (ValueError naming it)."""
    scenes = tuple(scenes)
    if not scenes or not all(isinstance(s, Scene) for s in scenes):
        fail("scenes", "a non-empty sequence of mjxgrasp.Scene",
             repr([type(s).__name__ for s in scenes]) if scenes else "none")
    return scenes


def _mesh_key(element: ET.Element) -> str:
    """A mesh asset's MJCF without its name: equal keys compile to equal meshes."""
    attributes = sorted((k, v) for k, v in element.attrib.items() if k != "name")
    return repr(attributes)


def _meshes(root: ET.Element) -> dict[str, ET.Element]:
    asset = root.find("asset")
    return {} if asset is None else {m.get("name"): m for m in asset.findall("mesh")}


@dataclasses.dataclass(frozen=True)
class WorldSet:
    """Scenes of one structure as one MuJoCo Warp model with per-world fields (module docstring).

    Attributes:
      scenes: the W scenes, world w is scene w.
      model: the shared compiled trial model (``mujoco.MjModel``, set up for the trial), holding
        every scene's meshes.
      names: its gripper and object names (the first scene's; the indices are the same in every world).
      layout: its :class:`~mjxgrasp.trials.model.TrialLayout`, valid in every world.
      varying: field name -> (W, ...) values per world of the batchable fields that differ between
        the scenes, ``geom_dataid`` (indices into the shared mesh list) among them where meshes differ.
      static_poses: the poses of the static geoms (those of bodies welded to the world: the
        support's and fixed objects', :attr:`mjxgrasp.Scene.fixed`) where they differ between the
        scenes: ``(geoms (k,), geom_xpos (W, k, 3), geom_xquat (W, k, 4))``, from each scene's own
        model's kinematics; else None. MuJoCo Warp computes static geoms' poses once, in
        ``make_data``, from the shared model (world 0), and never again (mujoco_warp ``smooth.py``,
        ``_geom_local_to_global``), so the world engine writes each world's own into its data.
    """

    scenes: tuple
    model: object
    names: dict
    layout: TrialLayout
    varying: dict
    static_poses: tuple | None = None

    @classmethod
    def of(cls, scenes, gripper, config: TrialConfig) -> "WorldSet":
        """The world set of ``scenes`` (a non-empty sequence of :class:`mjxgrasp.Scene` of one structure)."""
        import mujoco

        scenes = checked_scenes(scenes)
        compiled = [_trial_model(s, gripper, config) for s in scenes]
        models, keys = [(m, names) for m, names, _ in compiled], [k for _, _, k in compiled]
        other = next((i for i, k in enumerate(keys) if k != keys[0]), None)
        if other is not None:
            fail("scenes", "scenes whose trial models have one structure (trials.worlds.group_by_structure splits "
                 "a list into such groups)", f"scene {other} of another structure than scene 0")
        documents = [merged_document(s.to_mjcf(), gripper, GRIPPER_NAME, names["objects"])[0]
                     for s, (_, names) in zip(scenes, models)]
        root = copy.deepcopy(documents[0])
        name_of_key = {_mesh_key(e): name for name, e in _meshes(root).items()}
        asset = root.find("asset")
        for w, document in enumerate(documents[1:], start=1):
            for name, element in _meshes(document).items():
                key = _mesh_key(element)
                if key not in name_of_key:
                    added = copy.deepcopy(element)
                    added.set("name", f"world{w}_{name}")
                    asset.append(added)
                    name_of_key[key] = added.get("name")
        names = models[0][1]
        model = prepare(mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode")), names, config)
        varying = {}
        for field in sorted(batchable_fields()):
            if field == "geom_dataid" or not hasattr(model, field):
                continue
            values = np.stack([np.asarray(getattr(m, field)) for m, _ in models])
            if not np.all(values == values[:1]):
                varying[field] = values
        dataid = np.stack([_dataid(m, _meshes(d), name_of_key, model) for (m, _), d in zip(models, documents)])
        if not np.all(dataid == np.asarray(model.geom_dataid)[None]):
            varying["geom_dataid"] = dataid
        return cls(scenes, model, names, TrialLayout(model, names, len(scenes[0].objects)), varying,
                   _static_poses(model, [m for m, _ in models]))


def _static_poses(model, world_models) -> tuple | None:
    """:attr:`WorldSet.static_poses` of the shared ``model`` from each world's own compiled model."""
    import mujoco

    body = np.asarray(model.geom_bodyid)
    static = np.flatnonzero((np.asarray(model.body_weldid)[body] == 0)
                            & (np.asarray(model.body_mocapid)[np.asarray(model.body_rootid)[body]] == -1))
    poses = []
    for m in world_models:
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)
        poses.append((data.geom_xpos[static].copy(), data.geom_xquat[static].copy()))
    xpos, xquat = (np.stack(p) for p in zip(*poses))
    if np.all(xpos == xpos[:1]) and np.all(xquat == xquat[:1]):
        return None
    return static, xpos, xquat


def _dataid(world_model, world_meshes: dict, name_of_key: dict, model) -> np.ndarray:
    """(ngeom,) the shared model's mesh index of every geom of one world (-1: not a mesh)."""
    import mujoco

    dataid = np.asarray(world_model.geom_dataid).copy()
    for g in np.flatnonzero(np.asarray(world_model.geom_type) == mujoco.mjtGeom.mjGEOM_MESH):
        own = world_model.mesh(int(dataid[g])).name
        dataid[g] = model.mesh(name_of_key[_mesh_key(world_meshes[own])]).id
    return dataid
