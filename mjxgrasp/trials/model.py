"""The trial model both engines run: the scene's MJCF with the gripper (jaw or cup) merged in,
and the indices into it that the engines' per-step bookkeeping needs.

Collision shapes: cylinders collide as prism hulls (:mod:`mjxgrasp.world.collision`).

Contact pads: every gripper geom that counts as a pad has a code (:data:`PAD_LEFT`,
:data:`PAD_RIGHT` for the jaw's pads, :data:`PAD_LIP` for the cup's lip; 0 for the rest).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from functools import lru_cache

import numpy as np

from .._checks import fail
from ..world.collision import prism_hulls
from ..grippers import GRIPPER_OPTION, check_gripper
from ..world.scene import Scene
from .protocol import TrialConfig

__all__ = ["GRIPPER_NAME", "MJX_MAX_CONTACTS", "PAD_LEFT", "PAD_LIP", "PAD_RIGHT", "TrialLayout",
           "classify_contacts", "gripper_object_contacts", "lift_directions", "merged_document", "pad_codes", "prepare",
           "prepared_model", "trial_model"]

#: MJCF name prefix of the gripper in trial models.
GRIPPER_NAME = "gripper"
#: MJX keeps this many contact candidates per step, the closest ones (MJX's ``max_contact_points``
#: custom numeric, which MuJoCo C ignores); without a cap MJX evaluates every candidate of every
#: geom pair (276 contacts, 1,099 constraint rows on the default scene: 20x slower per step).
#: Trials on the default scene had at most 28 contacts at once in MuJoCo C; the MJX engine
#: warns when a trial's active contacts reach the cap.
MJX_MAX_CONTACTS = 64
#: Pad codes of the jaw's left and right pads and of the cup's lip.
PAD_LEFT, PAD_RIGHT, PAD_LIP = 1, 2, 3
# Where the gripper sits in the compiled model before a trial places it (out of the way).
_PARK_POS = (0.0, 0.0, 1.0)


def pad_codes(suction: bool) -> tuple[int, ...]:
    """Pad codes of a gripper's contact pads: the cup's lip, or the jaw's two pads."""
    return (PAD_LIP,) if suction else (PAD_LEFT, PAD_RIGHT)


def trial_model(scene: Scene, gripper, *, name: str = GRIPPER_NAME):
    """The scene's MJCF with the gripper (jaw or cup) merged in.

    Both are parsed with ``xml.etree``; each section of the gripper's
    :class:`~mjxgrasp.grippers.MjcfFragment` is appended to the scene document's section
    of that name (created where missing), and the ``<option>`` attributes of
    :data:`~mjxgrasp.grippers.GRIPPER_OPTION` override the scene's. The gripper is parked
    1 m above the world origin; trials move it. Cylinder geoms collide as prism hulls
    (module docstring).

    Args:
      scene: a :class:`mjxgrasp.Scene`.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      name: the gripper's MJCF name prefix.

    Returns:
      ``(model, names)``: the ``mujoco.MjModel`` (its ``qpos0`` holds the scene's settled
      object poses) and the fragment's role -> MJCF name mapping, plus ``"objects"``: the
      object body names in scene order.
    """
    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.Scene", type(scene).__name__)
    check_gripper(gripper)
    object_names = tuple(f"object{i}_{o.name}" for i, o in enumerate(scene.objects))
    model, names = _merged_model(scene.to_mjcf(), gripper, name, object_names)
    return copy.copy(model), dict(names)


@lru_cache(maxsize=16)
def _merged_model(mjcf: str, gripper, name: str, object_names: tuple):
    """The merge of :func:`trial_model` (arguments already checked), compiled once per scene MJCF,
    gripper and name; callers get copies."""
    import mujoco

    root, names = merged_document(mjcf, gripper, name, object_names)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode")), names


def merged_document(mjcf: str, gripper, name: str, object_names: tuple) -> tuple[ET.Element, dict]:
    """The trial model's MJCF document before it is compiled (:func:`trial_model`) and its names."""
    root = ET.fromstring(mjcf)
    fragment = gripper.mjcf(name, pos=_PARK_POS, quat=(0.0, 1.0, 0.0, 0.0))
    for section, text in fragment.sections().items():
        if not text.strip():
            continue
        children = list(ET.fromstring(f"<{section}>{text}</{section}>"))
        target = root.find(section)
        if target is None:
            target = ET.SubElement(root, section)
        target.extend(children)
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(0, option)
    for key, value in GRIPPER_OPTION.items():
        option.set(key, value)
    prism_hulls(root)
    custom = root.find("custom")
    if custom is None:
        custom = ET.SubElement(root, "custom")
    ET.SubElement(custom, "numeric", name="max_contact_points", data=str(MJX_MAX_CONTACTS))
    names = dict(fragment.names)
    names["objects"] = object_names
    return root, names


def prepared_model(scene: Scene, gripper, config: TrialConfig):
    """:func:`trial_model` set up for ``config`` (:func:`prepare`)."""
    model, names = trial_model(scene, gripper)
    return prepare(model, names, config), names


def prepare(model, names: dict, config: TrialConfig):
    """A compiled trial model set up for ``config``, in place (and returned): its timestep; with
    ``config.sleep`` (on a support, neighbours not fixed: ``TrialConfig.sleep``) MuJoCo's
    sleeping on (``mjENBL_SLEEP``) and the gripper's kinematic tree marked as never sleeping
    (``mjSLEEP_AUTO_NEVER``, the policy MuJoCo's compiler gives actuated trees: the cup has no
    actuator, and a wrist waiting at the pre-grasp pose must not fall asleep before its target
    moves); in free-floating mode a support that collides with nothing (the world body's geoms
    lose contype / conaffinity), no gravity where ``config.gravity`` is False, and the collision's
    and the solver's ``config.ccd_iterations`` / ``config.solver_tolerance`` where set."""
    import mujoco

    model.opt.timestep = config.timestep
    if config.ccd_iterations is not None:
        model.opt.ccd_iterations = config.ccd_iterations
    if config.solver_tolerance is not None:
        model.opt.tolerance = config.solver_tolerance
    if config.free_floating:
        static = np.asarray(model.geom_bodyid) == 0
        model.geom_contype[static] = 0
        model.geom_conaffinity[static] = 0
        if not config.gravity:
            model.opt.gravity[:] = 0.0
    elif config.sleep and not config.fix_neighbours:
        model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
        wrist_tree = model.body_treeid[model.body(names["wrist"]).id]
        model.tree_sleep_policy[wrist_tree] = mujoco.mjtSleepPolicy.mjSLEEP_AUTO_NEVER
    return model


def lift_directions(config: TrialConfig, grasps_rotation: np.ndarray) -> np.ndarray:
    """(N, 3) unit direction along which each trial lifts and "risen" is measured: world +z on a
    support, -approach in free-floating mode."""
    rot = np.asarray(grasps_rotation, np.float64)
    if config.free_floating:
        return -rot[:, :, 2]
    return np.tile([0.0, 0.0, 1.0], (len(rot), 1))


class TrialLayout:
    """Indices into the trial model that the per-step bookkeeping needs (jaw or cup)."""

    def __init__(self, model, names, n_objects: int):
        import mujoco

        self.wrist_qadr = model.jnt_qposadr[model.joint(names["free_joint"]).id]
        self.mocap = model.body_mocapid[model.body(names["target"]).id]
        self.tcp = model.site(names["tcp"]).id
        wrist = model.body(names["wrist"]).id
        self.geom_gripper = model.body_rootid[model.geom_bodyid] == wrist
        self.gripper_body = np.unique(model.geom_bodyid[self.geom_gripper]).astype(np.int32)   # bodies with geoms
        self.geom_pad = np.zeros(model.ngeom, np.int8)           # 1 left pad, 2 right pad, 3 the cup's lip
        self.suction = "lip" in names
        if self.suction:
            self.actuator = -1
            self.geom_pad[model.geom(names["lip"]).id] = PAD_LIP
            self.lip_site = model.site(names["lip_site"]).id
            self.cup_body = model.body(names["cup"]).id
        else:
            self.actuator = model.actuator(names["actuator"]).id
            # the two finger joints' velocities add up to the rate of change of the opening
            self.finger_dofs = np.array([model.jnt_dofadr[model.joint(names[f"{side}_joint"]).id]
                                         for side in ("left", "right")], np.int64)
            self.geom_pad[model.geom(names["left_pad"]).id] = PAD_LEFT
            self.geom_pad[model.geom(names["right_pad"]).id] = PAD_RIGHT
        self.geom_object = np.full(model.ngeom, -1, np.int32)
        self.object_body = np.zeros(n_objects, np.int64)
        for i, body_name in enumerate(names["objects"]):
            self.object_body[i] = model.body(body_name).id
            self.geom_object[model.geom_bodyid == self.object_body[i]] = i
        joint = model.body_jntadr[self.object_body]
        #: (n,) bool: the object has a free joint (else it is fixed in place, :attr:`mjxgrasp.Scene.fixed`)
        self.object_free = joint >= 0
        free_q, free_v = model.jnt_qposadr[joint[self.object_free]], model.jnt_dofadr[joint[self.object_free]]
        # qpos / qvel indices of the free objects, in object order: 7 / 6 / 3 (linear) each
        self.object_q = _runs(free_q, 7)
        self.object_v = _runs(free_v, 6)
        self.object_lin = _runs(free_v, 3)
        self.n_free = int(self.object_free.sum())
        # object k's row among [free objects' rows, every object's body row] (object_pose, object_velocity)
        self._gather = np.where(self.object_free, np.cumsum(self.object_free) - 1,
                                self.n_free + np.arange(n_objects)).astype(np.int64)
        self.badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def object_pose(self, xp, qpos, xpos, xquat):
        """(B, n, 7) every object's position and quaternion: a free object's from its joint
        (``qpos`` (B, nq)), a fixed one's from its body (``xpos`` (B, nbody, 3), ``xquat`` (B, nbody, 4)),
        which never moves. ``xp`` is ``numpy`` or ``jax.numpy``."""
        b = qpos.shape[0]
        free = qpos[:, self.object_q].reshape(b, self.n_free, 7)
        if self.object_free.all():
            return free
        body = xp.concatenate([xpos[:, self.object_body], xquat[:, self.object_body]], axis=2)
        return xp.concatenate([free, body], axis=1)[:, self._gather]

    def object_velocity(self, xp, qvel):
        """(B, n, 3) every object's linear velocity (m/s) from ``qvel`` (B, nv); zero for a fixed one."""
        b = qvel.shape[0]
        free = qvel[:, self.object_lin].reshape(b, self.n_free, 3)
        if self.object_free.all():
            return free
        rest = xp.zeros((b, len(self.object_body), 3), qvel.dtype)
        return xp.concatenate([free, rest], axis=1)[:, self._gather]


def _runs(starts, length: int) -> np.ndarray:
    """(len(starts) * length,) int64: ``start, start + 1, ..., start + length - 1`` for each start."""
    return (np.asarray(starts, np.int64)[:, None] + np.arange(length)).reshape(-1)


def classify_contacts(geom_gripper, geom_pad, geom_object, geom, xp=np):
    """Per contact of (R, 2) geom pairs ``geom``: (gripper geom against a non-gripper geom, the
    object index of that other geom where it is an object's else -1, the gripper geom's pad code).

    ``geom_gripper`` / ``geom_pad`` / ``geom_object`` are a :class:`TrialLayout`'s per-geom
    arrays; ``xp`` is ``numpy`` (the C engine) or ``jax.numpy`` (traced, the MJX engine)."""
    g1, g2 = geom[:, 0], geom[:, 1]
    grip1, grip2 = geom_gripper[g1], geom_gripper[g2]
    other = grip1 != grip2
    obj = xp.where(other, xp.where(grip1, geom_object[g2], geom_object[g1]), -1)
    pad = xp.where(grip1, geom_pad[g1], geom_pad[g2])
    return other, obj, pad


def gripper_object_contacts(layout: TrialLayout, data):
    """(contact indices, object index, pad code) of every gripper-object contact."""
    geom = data.contact.geom
    if len(geom) == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty
    _, obj, pad = classify_contacts(layout.geom_gripper, layout.geom_pad, layout.geom_object, geom)
    idx = np.flatnonzero(obj >= 0)
    return idx, obj[idx], pad[idx]
