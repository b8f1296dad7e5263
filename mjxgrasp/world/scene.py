"""Scenes: objects resting on a table, in a tray or in a bin, as MJCF / MuJoCo models."""

from __future__ import annotations

import copy
import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._checks import fail, nonnegative_int
from ..rotations import matrix_to_quat
from ..camera import Camera, DepthFrame
from .collision import prism_hulls
from .objects import Object
from .render import depth_and_geoms, scene_geometry
from ..scenes import path as asset_path
from .synthetic import look_at

__all__ = ["Scene", "SUPPORTS", "PACKAGED_FOOD", "camera_profile"]

SUPPORTS = ("table", "tray", "bin")
TIMESTEP = 0.002            # s
SETTLE_SECONDS = 3.0        # simulated time at most
FALLEN_DEPTH = 0.05        # m below the support's top: an object there fell through it
SETTLED_SPEED = 0.005       # m/s and rad/s: every object slower than this counts as at rest
PLACEMENT_GAP = 0.005       # m between the bounding rectangles of neighbouring objects
DROP_HEIGHT = 0.002         # m above the support at which objects are released
DRAWS_PER_OBJECT = 300      # random positions tried for one object in one placement attempt
YAW_JITTER_DEG = 20.0       # yaw = k * 90 degrees + up to this much
PENETRATION_TOL = 0.001     # m: deeper contacts in a scene's start state are interpenetration (settled: ~0.1 mm)
QUAT_TOL = 0.01             # a pose quaternion whose norm is off 1 by more than this is refused, else normalised

# Packaged food of a meal-preparation line: (product, shape, size in metres, mass in kg, lying).
# Sizes and masses of common retail products (EU), measured on the packs:
PACKAGED_FOOD = (
    ("yogurt_cup", "cylinder", (0.0375, 0.035), 0.165, False),     # 150 g yogurt, 75 mm x 70 mm cup
    ("dessert_cup", "cylinder", (0.04, 0.025), 0.13, False),       # 125 g pudding, 80 mm x 50 mm
    ("butter_portion", "box", (0.02, 0.015, 0.006), 0.021, False),  # 20 g portion, 40 x 30 x 12 mm
    ("jam_portion", "box", (0.024, 0.0165, 0.0075), 0.028, False),  # 25 g tray portion, 48 x 33 x 15 mm
    ("milk_carton", "box", (0.032, 0.02, 0.0475), 0.215, False),    # 200 ml carton, 64 x 40 x 95 mm
    ("sandwich_box", "box", (0.0625, 0.035, 0.03), 0.19, False),    # wedge pack as a box, 125 x 70 x 60 mm
    ("juice_bottle", "cylinder", (0.03, 0.09), 0.36, True),         # 330 ml PET bottle, 60 mm x 180 mm, lying
    ("cheese_pouch", "box", (0.06, 0.04, 0.005), 0.1, False),       # sliced cheese, 120 x 80 x 10 mm
)


def camera_profile(profile: str) -> tuple[int, int, float]:
    """(width, height, focal length in px) of a camera profile.

    "d435": 640x480, f = 615 px, a RealSense D435 depth stream aligned to its colour camera;
    "test": 160x120 with the same field of view (f = 153.75 px), for fast tests.
    """
    profiles = {"d435": (640, 480, 615.0), "test": (160, 120, 153.75)}
    if profile not in profiles:
        fail("profile", f"one of {sorted(profiles)}", repr(profile))
    return profiles[profile]


def _rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


LYING = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])   # body z axis along world y


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.asarray(values).reshape(-1))


def _object_xml(obj: Object, index: int, pose: np.ndarray, assets: ET.Element, fixed: bool) -> ET.Element:
    """The MJCF body of one object at ``pose`` (7,): with a free joint, or none where ``fixed``."""
    body = ET.Element("body", name=f"object{index}_{obj.name}", pos=_fmt(pose[:3]), quat=_fmt(pose[3:]))
    if not fixed:
        ET.SubElement(body, "freejoint", name=f"object{index}_joint")
    friction = f"{obj.friction:.6g} 0.005 0.0001"
    rgba = _fmt(obj.rgba)
    if obj.shape != "mesh":
        ET.SubElement(body, "geom", name=f"object{index}_geom", type=obj.shape, size=_fmt(obj.size),
                      mass=f"{obj.mass:.9g}", friction=friction, condim="4", rgba=rgba, group="0")
        return body
    m = obj.mesh
    i = m.inertia
    ET.SubElement(body, "inertial", pos="0 0 0", mass=f"{obj.mass:.9g}",
                  fullinertia=_fmt([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]))
    ET.SubElement(assets, "mesh", name=f"object{index}_visual", vertex=_fmt(m.vertices), face=_fmt(m.faces))
    ET.SubElement(body, "geom", name=f"object{index}_visual", type="mesh", mesh=f"object{index}_visual",
                  contype="0", conaffinity="0", group="2", rgba=rgba)
    for k, hull in enumerate(m.hulls):
        ET.SubElement(assets, "mesh", name=f"object{index}_hull{k}", vertex=_fmt(hull))
        ET.SubElement(body, "geom", name=f"object{index}_hull{k}", type="mesh", mesh=f"object{index}_hull{k}",
                      friction=friction, condim="4", group="3", rgba=rgba)
    return body


def _object_label(objects, i: int) -> str:
    """How errors name object ``i``: its index and name."""
    return f"{i} {objects[i].name!r}"


def _checked_poses(poses, objects) -> np.ndarray:
    """(n, 7) float64 poses of the n ``objects``: finite, quaternions normalised (norms within
    :data:`QUAT_TOL` of 1, e.g. rounded digits); a ValueError naming ``poses`` and the objects
    otherwise."""
    n = len(objects)
    expected = f"an ({n}, 7) array, per object x, y, z (metres) and a quaternion w, x, y, z"
    try:
        arr = np.asarray(poses)
    except ValueError:                                  # rows of different lengths
        fail("poses", expected, "rows of different lengths")
    if arr.dtype.kind not in "fiu" or arr.shape != (n, 7):
        fail("poses", expected, f"array of shape {arr.shape} and dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    broken = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if len(broken):
        fail("poses", "finite poses", "NaN or inf in the poses of objects "
             + ", ".join(_object_label(objects, i) for i in broken))
    norm = np.linalg.norm(arr[:, 3:], axis=1)
    off = np.flatnonzero(np.abs(norm - 1.0) > QUAT_TOL)
    if len(off):
        fail("poses", f"unit quaternions (w, x, y, z) in columns 3-6 (norm within {QUAT_TOL:g} of 1)",
             ", ".join(f"norm {norm[i]:.3g} for object {_object_label(objects, i)}" for i in off))
    arr[:, 3:] /= norm[:, None]
    return arr


def _checked_fixed(fixed, n: int) -> tuple:
    """``fixed`` as a tuple of n bools (an empty sequence: none fixed); a ValueError naming it otherwise."""
    expected = f"an empty sequence or {n} bools, one per object"
    if not isinstance(fixed, (list, tuple, np.ndarray)):
        fail("fixed", expected, type(fixed).__name__)
    if len(fixed) == 0:
        return (False,) * n
    if len(fixed) != n or not all(isinstance(f, (bool, np.bool_)) for f in fixed):
        fail("fixed", expected, repr(list(fixed))[:80])
    return tuple(bool(f) for f in fixed)


def _object_of_geom(model, objects) -> np.ndarray:
    """(ngeom,) int32: object index of every geom of a scene model, -1 for the support (world body)."""
    body_to_object = np.full(model.nbody, -1, np.int32)
    for i, obj in enumerate(objects):
        body_to_object[model.body(f"object{i}_{obj.name}").id] = i
    return body_to_object[model.geom_bodyid]


def _support_tree(support: str) -> ET.Element:
    if support not in SUPPORTS:
        fail("support", f"one of {SUPPORTS}", repr(support))
    return ET.fromstring(asset_path(f"{support}.xml").read_text())


def _placement_area(root: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    site = root.find(".//site[@name='placement_area']")
    return np.array(site.get("pos").split(), float), np.array(site.get("size").split(), float)[:2]


def _footprint(obj: Object, rotation: np.ndarray) -> tuple[np.ndarray, float]:
    """(xy half extents of the world-aligned bounding rectangle, half height) of a rotated object."""
    half = np.abs(rotation) @ obj.half_extents()
    return half[:2], float(half[2])


def _try_place(objects, lying, area_centre, area_half, rng) -> np.ndarray | None:
    """One attempt: largest footprint first, random draws each; None if some object finds no room.

    Yaw is a multiple of 90 degrees plus up to ``YAW_JITTER_DEG`` (packs on a line lie roughly
    aligned, and aligned bounding rectangles pack densely).
    """
    order = sorted(range(len(objects)), key=lambda i: -float(np.prod(objects[i].half_extents()[:2])))
    poses, rects = [None] * len(objects), []
    for i in order:
        obj = objects[i]
        for _ in range(DRAWS_PER_OBJECT):
            yaw = rng.integers(4) * np.pi / 2 + np.radians(rng.uniform(-YAW_JITTER_DEG, YAW_JITTER_DEG))
            rotation = _rotation_z(yaw) @ (LYING if lying[i] else np.eye(3))
            half_xy, half_z = _footprint(obj, rotation)
            room = area_half - half_xy
            if np.any(room < 0):
                continue
            xy = area_centre[:2] + rng.uniform(-room, room)
            if all(np.any(np.abs(xy - c) >= h + half_xy + PLACEMENT_GAP) for c, h in rects):
                break
        else:
            return None
        rects.append((xy, half_xy))
        poses[i] = np.concatenate([[*xy, area_centre[2] + half_z + DROP_HEIGHT], matrix_to_quat(rotation)])
    return np.array(poses).reshape(-1, 7)


def _place(objects, area_centre, area_half, rng, lying, attempts: int = 100) -> np.ndarray:
    """Random non-overlapping poses (n, 7) on the support's placement area (seeded ``rng``)."""
    for obj, lie in zip(objects, lying):
        half_xy, _ = _footprint(obj, LYING if lie else np.eye(3))
        if np.any(np.sort(half_xy) > np.sort(area_half)):
            fail("objects", f"objects that fit the placement area ({2 * area_half} m)",
                 f"{obj.name!r} with a footprint of {2 * half_xy} m{' lying' if lie else ''}")
    for _ in range(attempts):
        poses = _try_place(objects, lying, area_centre, area_half, rng)
        if poses is not None:
            return poses
    fail("objects", "objects that fit side by side on the support",
         f"no arrangement of {len(objects)} objects found in {attempts} attempts (fewer objects or a larger support)")


@dataclass(frozen=True, eq=False)
class Scene:
    """Objects resting on a support. Build with :meth:`from_objects` or :meth:`packaged_food`.

    World frame: z up, metres; the support's top surface (table top, tray or bin floor) is
    z = 0. Object ``i`` is the MJCF body ``object{i}_{name}`` with a free joint, unless it is
    fixed (:meth:`with_fixed`).

    A Scene built directly, ``Scene(objects, support, poses)``, starts at ``poses`` as given
    (call :meth:`settled` to let it come to rest), and they must be a state that can happen: an
    (n, 7) finite array, unit quaternions (a norm within :data:`QUAT_TOL` = 0.01 of 1 is
    normalised), and no interpenetration: no two objects, and no object and the support,
    overlap by more than :data:`PENETRATION_TOL` = 1 mm in the collision model the trials
    simulate (one ``mj_forward``; a settled scene's resting contacts are ~0.1 mm deep, objects
    placed exactly touching 0 mm). Else a ValueError names ``poses`` and the objects. An
    object wholly below the support, not in it, is not interpenetration (:meth:`settled`
    reports it as fallen through).

    Attributes:
      objects: the objects, in segmentation-id order.
      support: "table", "tray" or "bin".
      poses: (n, 7) float64 settled poses, position (m) and unit quaternion (w, x, y, z).
      seed: the placement seed.
      fixed: (n,) bools: objects fixed in place, bodies without a joint (MuJoCo welds them to
        the world): they collide as before but never move, and cost the simulation no degrees
        of freedom and no contacts with the support or with each other (:meth:`with_fixed`;
        the trials' ``fix_neighbours``). Default none (an empty sequence is none).
    """

    objects: tuple
    support: str
    poses: np.ndarray
    seed: int = 0
    fixed: tuple = ()

    def __post_init__(self):
        if not isinstance(self.objects, (list, tuple)):
            fail("objects", "a sequence of mjxgrasp.Object", type(self.objects).__name__)
        if not all(isinstance(o, Object) for o in self.objects):
            fail("objects", "a sequence of mjxgrasp.Object", [type(o).__name__ for o in self.objects])
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "poses", _checked_poses(self.poses, self.objects))
        object.__setattr__(self, "seed", nonnegative_int("seed", self.seed))
        object.__setattr__(self, "fixed", _checked_fixed(self.fixed, len(self.objects)))
        self._check_no_interpenetration()

    def _check_no_interpenetration(self) -> None:
        """Fail on ``poses`` where contacts at the start (collision model, every object free so that
        fixed ones are checked too; one ``mj_forward``) are deeper than :data:`PENETRATION_TOL`,
        naming each pair and its deepest overlap."""
        import mujoco

        free = self if not any(self.fixed) else self._same_state(fixed=(False,) * len(self.objects))
        model = free._collision_model             # MuJoCo drops contacts between bodies welded to the world
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        owner = _object_of_geom(model, self.objects)
        contacts = data.contact
        depth = {}
        for k in np.flatnonzero(contacts.dist[:data.ncon] < -PENETRATION_TOL):
            pair = tuple(sorted((int(o) for o in owner[contacts.geom[k]]), key=lambda o: (o < 0, o)))   # support last
            depth[pair] = max(depth.get(pair, 0.0), -float(contacts.dist[k]))
        if depth:
            name = {-1: f"the {self.support}", **{i: _object_label(self.objects, i) for i in range(len(self.objects))}}
            fail("poses", f"objects that do not interpenetrate each other or the {self.support} "
                 f"(by at most {PENETRATION_TOL * 1e3:g} mm)",
                 ", ".join(f"{name[a]} and {name[b]} overlapping by {d * 1e3:.3g} mm"
                           for (a, b), d in sorted(depth.items())))

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_objects(cls, objects, support: str = "table", seed: int = 0, *, lying=None,
                     settle: bool = True) -> "Scene":
        """Place ``objects`` at random, without interpenetration, and let them settle.

        Args:
          objects: sequence of :class:`Object` (names are made unique by their index).
          support: "table", "tray" or "bin".
          seed: placement seed (deterministic).
          lying: optional sequence of bools, True to lay an object on its side (body z
            along the support); default upright.
          settle: simulate (MuJoCo C) until every object rests, at most 3 s.
        """
        objects = tuple(objects)
        if not objects or not all(isinstance(o, Object) for o in objects):
            fail("objects", "a non-empty sequence of mjxgrasp.Object", [type(o).__name__ for o in objects])
        seed = nonnegative_int("seed", seed)
        if lying is None:
            lying = (False,) * len(objects)
        elif isinstance(lying, (list, tuple, np.ndarray)):
            lying = tuple(bool(x) for x in lying)
        else:
            fail("lying", f"a sequence of {len(objects)} bools", repr(lying))
        if len(lying) != len(objects):
            fail("lying", f"{len(objects)} flags, one per object", f"{len(lying)}")
        centre, half = _placement_area(_support_tree(support))
        poses = _place(objects, centre, half, np.random.default_rng(seed), lying)
        scene = cls(objects, support, poses, seed)
        return scene.settled() if settle else scene

    @classmethod
    def packaged_food(cls, n_objects: int = 6, seed: int = 0, support: str = "tray") -> "Scene":
        """A procedural tray of packaged food, as a meal-preparation line sees it.

        ``n_objects`` products drawn (seeded) from ``PACKAGED_FOOD`` — without repetition up to
        its length — with product sizes and masses of real packs, placed without
        interpenetration on the ``support`` and settled by simulation.
        """
        n = nonnegative_int("n_objects", n_objects)
        if n < 1:
            fail("n_objects", "at least 1", n)
        rng = np.random.default_rng(nonnegative_int("seed", seed))
        picks = [int(i) for i in rng.permutation(len(PACKAGED_FOOD))[:n]]
        picks += [int(i) for i in rng.integers(0, len(PACKAGED_FOOD), max(0, n - len(PACKAGED_FOOD)))]
        colours = rng.uniform(0.3, 0.95, (n, 3))
        objects, lying = [], []
        for k, i in enumerate(picks):
            name, shape, size, mass, lie = PACKAGED_FOOD[i]
            maker = getattr(Object, shape)
            args = (size,) if shape == "box" else size
            objects.append(maker(*args, name=name, mass=mass, friction=0.5, rgba=(*colours[k], 1.0)))
            lying.append(lie)
        return cls.from_objects(objects, support, seed, lying=lying)

    def without(self, indices) -> "Scene":
        """The scene after the objects ``indices`` were taken out (a pick), settled again: what
        rested on them comes to rest anew (:meth:`settled`). The remaining objects keep their
        order (their segmentation ids shift down past the removed ones); at least one must remain."""
        n = len(self.objects)
        drop = np.asarray(indices).reshape(-1)
        if drop.dtype.kind not in "iu" or np.any((drop < 0) | (drop >= n)):
            fail("indices", f"object indices from 0 to {n - 1}", repr(np.asarray(indices).tolist()))
        keep = np.setdiff1d(np.arange(n), drop)
        if not len(keep):
            fail("indices", f"fewer than all {n} objects (a scene keeps at least one)", repr(drop.tolist()))
        return Scene([self.objects[i] for i in keep], self.support, self.poses[keep], self.seed,
                     tuple(self.fixed[i] for i in keep)).settled()

    def settled(self) -> "Scene":
        """The scene after simulating it (MuJoCo C) until all objects rest (at most 3 s), with the
        collision shapes of the trial model (cylinders as prism hulls, :mod:`mjxgrasp.world.collision`);
        fixed objects stay where they are."""
        import mujoco

        model = self._collision_model
        data = mujoco.MjData(model)
        steps = int(SETTLE_SECONDS / model.opt.timestep)
        for step in range(steps):
            mujoco.mj_step(model, data)
            if step * model.opt.timestep > 0.2 and np.max(np.abs(data.qvel), initial=0.0) < SETTLED_SPEED:
                break
        poses = self.poses.copy()                            # fixed objects keep theirs
        for i, obj in enumerate(self.objects):
            if not self.fixed[i]:
                adr = model.jnt_qposadr[model.body_jntadr[model.body(f"object{i}_{obj.name}").id]]
                poses[i] = data.qpos[adr:adr + 7]
        lost = ~np.all(np.isfinite(poses), axis=1) | ~(poses[:, 2] >= -FALLEN_DEPTH)
        if np.any(lost):
            which = ", ".join(f"{_object_label(self.objects, i)} (z = {poses[i, 2]:.3g} m)"
                              for i in np.flatnonzero(lost))
            fail("objects", f"objects that rest stably on the {self.support}",
                 f"objects that fell through it or diverged while settling: {which}")
        poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        return Scene(self.objects, self.support, poses, self.seed, self.fixed)

    def reordered(self, order) -> "Scene":
        """The same scene with its objects in ``order`` (a permutation of 0 .. n-1: object k of
        the result is this scene's object ``order[k]``, at its pose, fixed if it was). The state
        is this scene's, so it is not checked again (no interpenetration test, no compile)."""
        order = np.asarray(order)
        if (order.dtype.kind not in "iu" or order.shape != (len(self.objects),)
                or not np.array_equal(np.sort(order), np.arange(len(self.objects)))):
            fail("order", f"a permutation of 0 .. {len(self.objects) - 1}", repr(order.tolist()))
        return self._same_state(objects=tuple(self.objects[i] for i in order), poses=self.poses[order],
                                fixed=tuple(self.fixed[i] for i in order))

    def with_fixed(self, indices) -> "Scene":
        """The same scene with the objects ``indices`` fixed in place (the ``fixed`` attribute; the
        others free, as they were or not). The state is this scene's, not checked again."""
        n = len(self.objects)
        fix = np.asarray(indices).reshape(-1)
        if (fix.dtype.kind not in "iu" and fix.size) or np.any((fix < 0) | (fix >= n)):
            fail("indices", f"object indices from 0 to {n - 1}", repr(np.asarray(indices).tolist()))
        fixed = set(fix.tolist())
        return self._same_state(fixed=tuple(i in fixed for i in range(n)))

    def _same_state(self, **changes) -> "Scene":
        """A copy with ``changes`` to its fields, made without the checks of a new state."""
        scene = object.__new__(Scene)
        for name in ("objects", "support", "poses", "seed", "fixed"):
            object.__setattr__(scene, name, changes.get(name, getattr(self, name)))
        return scene

    # ---- models -------------------------------------------------------------------------
    @cached_property
    def _collision_model(self):
        """The scene's ``mujoco.MjModel`` with the collision shapes of the trial model (cylinders as
        prism hulls, :mod:`mjxgrasp.world.collision`), at the scene's poses; compiled once per Scene,
        for the start check and :meth:`settled` (which does not change it)."""
        import mujoco

        root = ET.fromstring(self.to_mjcf())
        prism_hulls(root)
        return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))

    def to_mjcf(self) -> str:
        """The scene as an MJCF string; the objects' body poses are the settled ones (made once per
        Scene: every model of the scene, the trial models included, starts from this string)."""
        return self._mjcf

    @cached_property
    def mjcf_digest(self) -> str:
        """The SHA-256 hex digest of :meth:`to_mjcf`, made once per Scene: a key of what is compiled
        from the MJCF (equal digests, equal models) that costs no rehashing of a mesh scene's
        megabytes each time it is looked up."""
        return hashlib.sha256(self.to_mjcf().encode()).hexdigest()

    @cached_property
    def _mjcf(self) -> str:
        root = _support_tree(self.support)
        root.set("model", f"mjxgrasp_{self.support}_scene")
        root.insert(0, ET.Element("compiler", angle="radian", autolimits="true"))
        root.insert(1, ET.Element("option", timestep=f"{TIMESTEP}", integrator="implicitfast", cone="elliptic",
                                  impratio="10"))
        visual = ET.Element("visual")
        ET.SubElement(visual, "global", offwidth="1280", offheight="960")
        root.insert(2, visual)
        assets = ET.Element("asset")
        root.insert(3, assets)
        world = root.find("worldbody")
        for name, cam in self.cameras().items():
            world.append(_camera_xml(name, cam))
        for i, (obj, pose, fixed) in enumerate(zip(self.objects, self.poses, self.fixed)):
            world.append(_object_xml(obj, i, pose, assets, fixed))
        if len(assets) == 0:
            root.remove(assets)
        ET.indent(root)
        return ET.tostring(root, encoding="unicode")

    def model(self):
        """A ``mujoco.MjModel`` of the scene (a copy, the caller's to change); its initial state
        (qpos0) is the settled one. The MJCF is compiled once per Scene (:attr:`render_model`)."""
        return copy.copy(self.render_model[0])

    def object_poses(self) -> np.ndarray:
        """(n, 7) float64: position (m) and quaternion (w, x, y, z) of every object."""
        return self.poses.copy()

    # ---- cameras and rendering ----------------------------------------------------------
    def cameras(self, profile: str = "d435") -> dict[str, Camera]:
        """The camera rig: "overhead" (0.6 m above the placement area's centre, looking down)
        and "angled" (45 degrees from the front, 0.7 m from the centre)."""
        centre, _ = _placement_area(_support_tree(self.support))
        w, h, f = camera_profile(profile)
        intrinsics = dict(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
        return {
            "overhead": Camera(**intrinsics, pose=look_at(centre + [0, 0, 0.6], centre)),
            "angled": Camera(**intrinsics, pose=look_at(centre + [0, -0.495, 0.495], centre, up=(0, 0, 1))),
        }

    def default_camera(self, profile: str = "d435") -> Camera:
        """The overhead camera of the rig (see :meth:`cameras`)."""
        return self.cameras(profile)["overhead"]

    @cached_property
    def render_model(self):
        """``(model, data)``: the scene's ``mujoco.MjModel`` and an ``MjData`` at its settled state
        (forward kinematics done), for rendering and ray casting; made once per Scene."""
        import mujoco

        model = mujoco.MjModel.from_xml_string(self.to_mjcf())
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        return model, data

    @cached_property
    def geometry(self):
        """The scene's render geoms as arrays (:class:`mjxgrasp.world.render.SceneGeometry`), for the
        JAX renderer and the MJX engine's seal rays; made once per Scene."""
        return scene_geometry(self)

    def segment_of_geom(self) -> np.ndarray:
        """(ngeom,) int32: object index of every geom, -1 for the support (world body)."""
        return _object_of_geom(self.render_model[0], self.objects)

    def render_depth(self, camera: Camera | None = None, *, noise=None, seed: int = 0,
                     engine: str = "mujoco") -> DepthFrame:
        """Depth and segmentation of the scene seen by ``camera`` (default: the overhead camera).

        Args:
          camera: a :class:`Camera` with a pose.
          noise: optional :class:`mjxgrasp.world.noise.DepthNoise` sensor model (seeded by ``seed``).
          engine: "mujoco" (MuJoCo C rays, ``mj_multiRay``) or "jax" (batched JAX ray casting
            of :mod:`mjxgrasp.kernels.raycast`, the GPU path).

        Returns:
          :class:`DepthFrame` with ``segmentation``: object index, -1 support, -2 nothing hit.
        """
        camera = camera or self.default_camera()
        if camera.pose is None:
            fail("camera", "a camera with a pose in the scene's world frame", "pose=None")
        depth, geom = depth_and_geoms(self, camera, engine)
        seg = np.where(geom >= 0, self.segment_of_geom()[np.maximum(geom, 0)], -2).astype(np.int32)
        if not np.any(depth > 0):
            fail("camera", "a camera that sees the scene", "a view in which no ray hits any geometry")
        frame = DepthFrame(depth, camera, segmentation=seg)
        if noise is not None:
            frame = noise.apply(frame, seed)
        return frame


def _camera_xml(name: str, camera: Camera) -> ET.Element:
    """MJCF camera (MuJoCo cameras look along -z with y up: our y and z axes flipped)."""
    r = camera.pose[:3, :3]
    fovy = np.degrees(2 * np.arctan(camera.height / 2 / camera.fy))
    return ET.Element("camera", name=name, pos=_fmt(camera.pose[:3, 3]), xyaxes=_fmt([*r[:, 0], *(-r[:, 1])]),
                      fovy=f"{fovy:.9g}", resolution=f"{camera.width} {camera.height}")
