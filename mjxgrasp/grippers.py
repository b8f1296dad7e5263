"""Gripper records and their MJCF: a suction cup and a parallel-jaw gripper.

Both grippers are *floating* tools driven by a 6-DoF wrist target, as a robot arm would
drive them: a mocap body ``<name>_target`` (set ``data.mocap_pos`` / ``data.mocap_quat``)
is welded by a soft equality constraint to a free-jointed body ``<name>_wrist`` that
carries the tool. The wrist therefore moves by physics, so contacts see real
velocities, and its weight is compensated (``gravcomp``) as an arm would do.

Frames (fixed by :class:`mjxgrasp.GraspSet`): the wrist body's frame *is* the tool-centre
point (TCP) frame, marked by the site ``<name>_tcp``: z is the approach direction (from
the gripper into the surface), x the closing direction of a jaw (arbitrary but fixed for
suction), y = z x x. The TCP is the point midway between the pad centres for a jaw and
the centre of the cup's lip (its contact point) for suction. Placing a gripper at a grasp
is therefore: ``mocap_pos = grasp.position``, ``mocap_quat = quat(grasp.rotation)``, with
the wrist's free joint set to the same pose.

Each record builds an :class:`MjcfFragment` (its assets, defaults, bodies, contact
exclusions, tendons, equalities, actuators and sensors as separate XML strings, all
names prefixed with the gripper's name) that a scene builder merges into a larger model,
and a standalone model (:meth:`ParallelJaw.standalone_mjcf`,
:meth:`SuctionCup.standalone_mjcf`) that loads in plain MuJoCo; the packaged files
``scenes/parallel_jaw.xml`` and ``scenes/suction_gripper.xml`` are those models with
default parameters. Regenerate them with
``python -c "import mjxgrasp.grippers as g; g.write_standalone_scenes()"`` (a test fails
when they differ from the generated text).

MJX compatibility: every gripper geom is a box, a capsule or a (convex) mesh, and the
models load with ``mujoco.mjx.put_model``. MJX's JAX backend has no box-cylinder,
box-ellipsoid, mesh-cylinder or mesh-ellipsoid collisions; the trial models
(:func:`mjxgrasp.trials.model.trial_model`) collide cylinders as prism hulls for that reason.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field, fields
from typing import Mapping

import numpy as np

from ._checks import fail, float_array, positive_number
from .files import write_text

__all__ = ["SuctionCup", "ParallelJaw", "MjcfFragment", "check_gripper", "mjcf_document", "GRIPPER_OPTION",
           "write_standalone_scenes"]

#: ``<option>`` attributes the gripper models are tuned for (2 ms steps; implicit
#: integration of the jaw's drive damping; elliptic friction cones with a high
#: ``impratio`` so that held objects do not creep). Scene builders should use them; a
#: longer time step than 2 ms would soften the jaw's pad contacts (see ParallelJaw).
GRIPPER_OPTION: Mapping[str, str] = {
    "timestep": "0.002", "integrator": "implicitfast", "cone": "elliptic", "impratio": "10",
}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
SECTIONS = ("asset", "default", "worldbody", "contact", "tendon", "equality", "actuator", "sensor")

# Weld between the mocap target and the wrist: 10 ms time constant (5 time steps),
# critically damped. A moving target is followed with a lag of about 2 x 10 ms x speed
# (2 mm at 0.1 m/s) and a 5 cm step settles to < 1 mm in 0.15 s; softer would lag more,
# stiffer (near 2 time steps) would make impacts of the tool on objects violent.
_WELD_SOLREF = "0.01 1"
_WELD_SOLIMP = "0.95 0.99 0.001"


def _f(x: float) -> str:
    """A number for MJCF: up to 6 significant digits, no exponent for usual sizes."""
    s = f"{float(x):.6g}"
    return "0" if s == "-0" else s


def _v(*xs) -> str:
    return " ".join(_f(round(float(x), 9)) for x in xs)


def _check_name(name) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        fail("name", "an identifier of letters, digits and underscores (MJCF name prefix)", repr(name))
    return name


def _check_pose(pos, quat) -> tuple[np.ndarray, np.ndarray]:
    p = float_array("pos", pos, (3,)).astype(np.float64)
    q = float_array("quat", quat, (4,)).astype(np.float64)
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        fail("quat", "a non-zero quaternion (w, x, y, z)", tuple(q.tolist()))
    return p, q / n


def _positive_triple(name: str, value, what: str) -> tuple[float, float, float]:
    try:
        vals = tuple(value)
    except TypeError:
        vals = None
    if (vals is None or len(vals) != 3 or any(
            isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0
            for v in vals)):
        fail(name, f"three finite numbers > 0 ({what}) in metres", repr(value))
    return tuple(float(v) for v in vals)


def _in_range(name: str, value, lo: float | None, hi: float, unit: str, source: str) -> float:
    """A number in ``[lo, hi]`` (``(0, hi]`` when ``lo`` is None)."""
    v = positive_number(name, value)
    if not (lo is None or lo <= v) or v > hi:
        want = f"more than 0 and at most {hi:g} {unit}" if lo is None else f"{lo:g} to {hi:g} {unit}"
        fail(name, f"{want} ({source})", repr(value))
    return v


def _overrides(cls, preset: dict, overrides: dict):
    known = {f.name for f in fields(cls)}
    for key in overrides:
        if key not in known:
            fail(key, f"a {cls.__name__} field ({', '.join(sorted(known))})", "an unknown preset argument")
    return cls(**{**preset, **overrides})


@dataclass(frozen=True)
class MjcfFragment:
    """The MJCF of one gripper, split by top-level section, ready to merge into a model.

    Each string holds the *children* of the section of that name (e.g. ``worldbody`` holds
    ``<body .../>`` elements); empty strings mean nothing to add. All names and default
    classes start with ``<name>_`` so several fragments can share a model. A scene
    builder pastes each string into its own section (or calls :func:`mjcf_document`),
    and should use :data:`GRIPPER_OPTION`.

    Attributes:
      name: the prefix.
      asset, default, worldbody, contact, tendon, equality, actuator, sensor: XML text.
      names: role -> MJCF name of the elements later code addresses, e.g. ``"target"``
        (mocap body), ``"wrist"`` (free body), ``"free_joint"``, ``"weld"`` (equality),
        ``"tcp"`` (site); the jaw adds ``"actuator"``, ``"tendon"``, ``"left_finger"``,
        ``"right_finger"``, ``"left_pad"``, ``"right_pad"`` (geoms) ...; the cup adds
        ``"cup"``, ``"lip"`` (geom), ``"lip_site"``, ``"lip_joint"``.
    """

    name: str
    asset: str = ""
    default: str = ""
    worldbody: str = ""
    contact: str = ""
    tendon: str = ""
    equality: str = ""
    actuator: str = ""
    sensor: str = ""
    names: Mapping[str, str] = field(default_factory=dict, hash=False)

    def sections(self) -> dict[str, str]:
        """Section name -> XML children, in the order MJCF files usually list them."""
        return {s: getattr(self, s) for s in SECTIONS}


def _indent(text: str, spaces: int) -> str:
    pad = " " * spaces
    return "\n".join(pad + line if line.strip() else "" for line in text.strip("\n").splitlines())


def mjcf_document(*fragments: MjcfFragment, model: str = "mjxgrasp", worldbody: str = "",
                  option: Mapping[str, str] | None = None, floor: bool = True, comment: str = "") -> str:
    """A complete MJCF model of ``fragments`` (and extra ``worldbody`` XML).

    Args:
      fragments: gripper fragments (distinct names).
      model: the model's name.
      worldbody: extra children of ``<worldbody>`` (tables, objects), placed first.
      option: ``<option>`` attributes; default :data:`GRIPPER_OPTION`.
      floor: add a light and a ground plane ``floor`` at z = 0.
      comment: text of a leading XML comment.

    Returns:
      The XML text; loads with ``mujoco.MjModel.from_xml_string``.
    """
    opt = dict(GRIPPER_OPTION if option is None else option)
    lines = [f'<mujoco model="{model}">']
    if comment:
        text = [ln.strip() for ln in comment.strip().splitlines()]
        lines.append("  <!-- " + "\n       ".join(text) + " -->")
    lines.append('  <compiler angle="radian" autolimits="true"/>')
    lines.append("  <option " + " ".join(f'{k}="{v}"' for k, v in opt.items()) + "/>")
    if floor:
        lines.append('  <visual>\n    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>\n  </visual>')
    body = "\n".join(s for s in [
        '<light pos="0 0 1.5" dir="0 0 -1" directional="true"/>\n'
        '<geom name="floor" type="plane" size="1 1 0.05" rgba="0.82 0.84 0.86 1"/>' if floor else "",
        worldbody.strip("\n")] if s)
    for section in SECTIONS:
        parts = [getattr(f, section).strip("\n") for f in fragments if getattr(f, section).strip()]
        if section == "worldbody" and body:
            parts.insert(0, body)
        if parts:
            lines.append(f"  <{section}>")
            lines.extend(_indent(p, 4) for p in parts)
            lines.append(f"  </{section}>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _floating_base(name: str, pos: np.ndarray, quat: np.ndarray, mass_note: str) -> tuple[str, str]:
    """(target body XML, opening tag of the wrist body with its free joint and TCP site)."""
    p, q = _v(*pos), _v(*quat)
    target = (f'<body name="{name}_target" mocap="true" pos="{p}" quat="{q}">\n'
              f'  <site name="{name}_target" type="sphere" size="0.006" rgba="0.9 0.2 0.2 0.4" group="5"/>\n'
              f'</body>')
    wrist = (f'<body name="{name}_wrist" pos="{p}" quat="{q}" gravcomp="1">\n'
             f'  <!-- {mass_note} -->\n'
             f'  <freejoint name="{name}_free"/>\n'
             f'  <site name="{name}_tcp" type="sphere" size="0.004" rgba="0.1 0.8 0.1 0.6" group="4"/>')
    return target, wrist


def _weld(name: str) -> str:
    return (f'<weld name="{name}_weld" body1="{name}_target" body2="{name}_wrist" relpose="0 0 0 1 0 0 0" '
            f'solref="{_WELD_SOLREF}" solimp="{_WELD_SOLIMP}"/>')


def _base_names(name: str) -> dict[str, str]:
    return {"target": f"{name}_target", "target_site": f"{name}_target", "wrist": f"{name}_wrist",
            "free_joint": f"{name}_free", "weld": f"{name}_weld", "tcp": f"{name}_tcp"}


@dataclass(frozen=True)
class SuctionCup:
    """A single suction cup on a straight tool.

    Defaults describe a common 20 mm bellows cup on a vacuum ejector.

    Attributes:
      diameter: outer lip diameter in metres (> 0). Also the pruning distance between
        candidates (seed 002).
      vacuum: pressure difference across the sealed cup in Pa (ambient minus cup);
        60 kPa is a typical ejector level. The pull limit is ``vacuum * area``.
      lip_tolerance: metres the surface under the rim may deviate from the rim plane and
        still seal (the lip's compliance); a 3 mm bellows lip seals on a sphere of radius
        down to about r^2 / (2 * 3 mm) (17 mm for this cup).
      column_height: metres of free space required along the approach above the cup
        (the cup, its bellows and the tool flange).
      cup_length: metres from the lip to the cup's mount (the compliant part; < column_height).
      lip_travel: metres the cup can be pushed back along its axis (bellows stroke,
        < cup_length).
      lip_stiffness: axial stiffness of the bellows in N/m (a 20 mm bellows cup
        compresses a few millimetres under a few newtons: ~1000 N/m).
      mass: tool mass in kg (shaft and cup; weight-compensated in the model).
      evacuation_time: seconds for the vacuum pull to rise (linearly) from 0 to
        ``vacuum * area`` once the lip has sealed: the ejector evacuating the cup, tens of
        milliseconds for a small cup (> 0; not part of the MJCF, used by the trial engines).
      max_tilt: radians the bellows lets the lip tilt against the tool axis (the cup's
        angle compensation). Default (None): ``atan(lip_travel / radius)``, the tilt at which
        one side of the lip ring has used the whole stroke while the opposite side is relaxed
        (26.6 degrees for this cup); 0 gives a rigid lip (no tilt joints: the cup before the bellows could tilt).
      max_stretch: largest relative stretch of one perimeter spring of the lip ring (the
        segment between two neighbouring rim points, :mod:`mjxgrasp.trials.seal_model`) that
        still seals: 0.1 lets the elastomer lip span a step of about 0.46 segment lengths
        (1.8 mm on the 16-point ring of this cup) and no more.

    MJCF (:meth:`mjcf`): the wrist body carries the tool shaft (a capsule on the approach
    axis, half the cup's radius, up to ``column_height`` behind the lip) and the cup body
    ``<name>_cup``, which slides along the approach axis on ``<name>_lip_slide`` (range
    ``[-lip_travel, 0]``, 0 = relaxed, with stiff end stops) held by a spring of
    ``lip_stiffness`` and damped near critically, and (unless ``max_tilt`` is 0) tilts about
    the lip face's centre on two hinges across the axis, ``<name>_lip_tilt_x`` and
    ``<name>_lip_tilt_y`` (range ``[-max_tilt, max_tilt]``, held by
    :attr:`tilt_stiffness`, damped with a 0.1 s relaxation time): the bellows conforms to a
    surface the lip meets at an angle. The lip's compliance is a joint, not a soft contact, so the contact
    itself stays stiff (no sinking: priority 1 gives its contacts the lip's solref 4 ms,
    solimp 0.95-0.99 and friction 1, as :class:`ParallelJaw`'s pads) and the compression
    is a state that the vacuum model and the labels can read (sensor
    ``<name>_lip_compression``). The cup is a convex
    16-sided prism mesh (so that MJX collides it with boxes and meshes) of the configured
    diameter and ``cup_length``; its lip face is at the TCP when relaxed, where the site
    ``<name>_lip`` (on the cup) sits. The vacuum itself is not in the MJCF: the rollout's
    vacuum model applies the pull (at most :attr:`max_pull`) while the lip is sealed.
    """

    diameter: float = 0.02
    vacuum: float = 60_000.0
    lip_tolerance: float = 0.003
    column_height: float = 0.10
    cup_length: float = 0.02
    lip_travel: float = 0.005
    lip_stiffness: float = 1000.0
    mass: float = 0.3
    evacuation_time: float = 0.05
    max_tilt: float | None = None
    max_stretch: float = 0.1

    def __post_init__(self):
        for name in ("diameter", "vacuum", "lip_tolerance", "column_height", "cup_length", "lip_travel",
                     "lip_stiffness", "mass", "evacuation_time", "max_stretch"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        if self.max_tilt is not None:
            tilt = self.max_tilt
            if isinstance(tilt, bool) or not isinstance(tilt, numbers.Real) or not 0 <= tilt < math.pi / 2:
                fail("max_tilt", "None or an angle in radians in [0, pi/2)", repr(tilt))
            object.__setattr__(self, "max_tilt", float(tilt))
        if self.cup_length >= self.column_height:
            fail("cup_length", f"less than column_height = {self.column_height:g} m", repr(self.cup_length))
        if self.lip_travel >= self.cup_length:
            fail("lip_travel", f"less than cup_length = {self.cup_length:g} m", repr(self.lip_travel))

    @property
    def radius(self) -> float:
        """Lip radius in metres."""
        return 0.5 * self.diameter

    @property
    def area(self) -> float:
        """Sealed area in square metres."""
        return math.pi * self.radius ** 2

    @property
    def max_pull(self) -> float:
        """Largest normal pull in newtons the vacuum can hold: ``vacuum * area``."""
        return self.vacuum * self.area

    @property
    def tilt_limit(self) -> float:
        """Radians the lip can tilt: ``max_tilt``, or ``atan(lip_travel / radius)`` where it is None."""
        return math.atan2(self.lip_travel, self.radius) if self.max_tilt is None else self.max_tilt

    @property
    def tilt_stiffness(self) -> float:
        """The bellows' stiffness against tilting the lip, N m / rad: a ring of axial springs of
        total stiffness ``lip_stiffness`` at the lip radius resists a tilt ``theta`` with the moment
        ``lip_stiffness * radius**2 / 2 * theta`` (each spring compressed by ``r cos(phi) theta``)."""
        return 0.5 * self.lip_stiffness * self.radius ** 2

    # Mass of the moving cup (kg), its axial damping ratio.
    _CUP_MASS = 0.01
    _LIP_DAMPING_RATIO = 1.0
    # The bellows' end stops (the slide's limits): stiff like the lip contact (4 ms, critically
    # damped). MuJoCo's default limit (20 ms on the 10 g cup) let a lifted load pull the cup
    # several mm past its stop, and objects rocked off the lip.
    _STOP_SOLREF = (0.004, 1.0)
    # Rotor inertia added to each tilt hinge (kg m^2), 60 times the 20 mm cup's own (1.6e-6):
    # a lighter hinge, squeezed between the cup and a sealed load by the vacuum's pull, chatters
    # at the 2 ms step (measured on a 514 g scanned sugar box, cup over its centre of mass and
    # 3 and 5 cm off it: dropped at the lift at 4e-6 and 2e-5, held from 5e-5 on; the same drops,
    # of a physical overload only, from 5e-5 to 2e-4 at twice its mass).
    _TILT_ARMATURE = 1e-4
    # The bellows elastomer's relaxation time (s): the tilt hinges' damping over their stiffness.
    _TILT_RELAXATION = 0.1

    def mjcf(self, name: str = "gripper", *, pos=(0.0, 0.0, 0.3), quat=(0.0, 1.0, 0.0, 0.0)) -> MjcfFragment:
        """The cup's MJCF fragment.

        Args:
          name: prefix of every MJCF name (letters, digits, underscores).
          pos: initial TCP position in metres (world frame), for target and wrist alike.
          quat: initial TCP orientation (w, x, y, z); the default points the approach
            (z) straight down, x along world x.

        Returns:
          An :class:`MjcfFragment`. Bodies ``<name>_target`` (mocap), ``<name>_wrist``
          (free joint ``<name>_free``, site ``<name>_tcp``, shaft geom ``<name>_shaft``),
          ``<name>_cup`` (slide joint ``<name>_lip_slide``, geom ``<name>_lip``, site
          ``<name>_lip``); weld ``<name>_weld``; sensor ``<name>_lip_compression``
          (joint position: 0 relaxed, negative when pushed back). No actuators.
        """
        name = _check_name(name)
        p, q = _check_pose(pos, quat)
        r, L = self.radius, self.cup_length
        a = max(0.5 * r, 0.003)                                   # shaft radius
        z0, z1 = -(L + a), -(self.column_height - a)              # capsule axis ends
        shaft_mass = max(self.mass - self._CUP_MASS, 1e-3)
        k = self.lip_stiffness
        damping = 2.0 * self._LIP_DAMPING_RATIO * math.sqrt(k * self._CUP_MASS)
        n = 16                                                    # MJX wants <= 20 per face
        ang = [2 * math.pi * i / n for i in range(n)]
        verts = " ".join(_v(r * math.cos(t), r * math.sin(t), z) for z in (-L, 0.0) for t in ang)
        target, wrist = _floating_base(name, p, q, f"tool {_f(self.mass)} kg; TCP = lip centre, z = approach")
        worldbody = "\n".join([
            target,
            wrist,
            f'  <geom name="{name}_shaft" type="capsule" size="{_f(a)}" fromto="{_v(0, 0, z0, 0, 0, z1)}" '
            f'mass="{_f(shaft_mass)}" rgba="0.55 0.57 0.6 1"/>',
            f'  <body name="{name}_cup" gravcomp="1">',
            f'    <joint name="{name}_lip_slide" type="slide" axis="0 0 1" range="{_v(-self.lip_travel, 0)}" '
            f'stiffness="{_f(k)}" springref="0" damping="{_f(damping)}" solreflimit="{_v(*self._STOP_SOLREF)}"/>',
            *self._tilt_joints(name),
            f'    <geom name="{name}_lip" class="{name}_cup" mesh="{name}_cup" mass="{_f(self._CUP_MASS)}"/>',
            f'    <site name="{name}_lip" type="cylinder" size="{_v(r, 0.0005)}" rgba="0.2 0.4 0.9 0.5" group="4"/>',
            "  </body>",
            "</body>",
        ])
        default = (f'<default class="{name}_cup">\n'
                   f'  <geom type="mesh" friction="1 0.005 0.0001" condim="4" solref="0.004 1" '
                   f'solimp="0.95 0.99 0.001" priority="1" rgba="0.15 0.35 0.75 1"/>\n'
                   f'</default>')
        names = {**_base_names(name), "shaft": f"{name}_shaft", "cup": f"{name}_cup", "lip": f"{name}_lip",
                 "lip_site": f"{name}_lip", "lip_joint": f"{name}_lip_slide",
                 "lip_sensor": f"{name}_lip_compression"}
        return MjcfFragment(
            name=name,
            asset=f'<mesh name="{name}_cup" vertex="{verts}"/>',
            default=default,
            worldbody=worldbody,
            equality=_weld(name),
            sensor=f'<jointpos name="{name}_lip_compression" joint="{name}_lip_slide"/>',
            names=names,
        )

    def _tilt_joints(self, name: str) -> list[str]:
        """The lip's two tilt hinges (none for a rigid lip): about x and y through the lip face's
        centre, held by :attr:`tilt_stiffness` and damped with the elastomer's relaxation time
        ``_TILT_RELAXATION`` (damping = stiffness x 0.1 s), plus ``_TILT_ARMATURE``.

        The damping is the bellows', not the light cup's: a held object hangs from the hinges
        as a pendulum of 100 to 1,000 times the cup's inertia, which damping sized for the cup
        alone (critical for it) leaves swinging under the shake until the lip slips and the
        seal breaks (measured on 12 trays of scanned groceries, top three candidates: 7 of 12
        trays held one with damping critical for the cup, 12 of 12 with the 0.1 s relaxation;
        0.2 s: 10 of 12, the lip too slow to conform during the press)."""
        limit = self.tilt_limit
        if limit == 0:
            return []
        k = self.tilt_stiffness
        damping = k * self._TILT_RELAXATION
        return [f'    <joint name="{name}_lip_tilt_{axis}" type="hinge" pos="0 0 0" axis="{vec}" '
                f'range="{_v(-limit, limit)}" stiffness="{_f(k)}" springref="0" damping="{_f(damping)}" '
                f'armature="{_f(self._TILT_ARMATURE)}" solreflimit="{_v(*self._STOP_SOLREF)}"/>'
                for axis, vec in (("x", "1 0 0"), ("y", "0 1 0"))]

    def standalone_mjcf(self, name: str = "gripper") -> str:
        """A complete model: this cup 0.3 m above a floor, pointing down. Loads in plain MuJoCo."""
        return mjcf_document(self.mjcf(name), model="mjxgrasp_suction_gripper", comment=(
            f"Suction gripper generated by mjxgrasp.SuctionCup(diameter={self.diameter:g}) "
            "(mjxgrasp.grippers.write_standalone_scenes); do not edit by hand.\n"
            f"Drive it by moving the mocap body {name}_target; "
            "view: python -m mujoco.viewer --mjcf=scenes/suction_gripper.xml"))


@dataclass(frozen=True)
class ParallelJaw:
    """A two-finger parallel-jaw gripper with box pads.

    Defaults describe a generic 85 mm two-finger gripper at a mid-range force; the
    presets :meth:`franka` and :meth:`robotiq_2f85` model two common grippers.

    Attributes:
      stroke: largest opening in metres (> 0): the gap between the pads goes from 0 to
        ``stroke``; each finger travels ``stroke / 2``.
      force: grip force in newtons (> 0): the normal force each pad presses on a held
        object (the fingers' actuator force limit).
      pad: (length, width, thickness) of each pad in metres: extent along the approach
        (z), across the jaw (y) and along the closing direction (x).
      finger_length: metres from the palm face to the fingertip (>= pad length); the
        pad sits at the tip.
      finger_thickness: metres of finger behind each pad, along x.
      pad_friction: sliding friction coefficient of the pads (rubber-like, high). The
        pads have contact priority (below), so a pad contact takes this coefficient
        whatever the object's friction is: it is the grasp's friction; the object's own
        friction governs its contacts with the support and with other objects.
      speed: closing speed in m/s (rate of change of the opening when the drive is at
        its force limit and nothing resists).
      mass: gripper mass in kg (housing and fingers; weight-compensated in the model).
      palm: (x, y, z) size of the housing box behind the fingers in metres, or None to
        size it from the stroke and pads.

    MJCF (:meth:`mjcf`): two finger bodies on slide joints along x under the wrist
    (``<name>_left_slide`` moves the -x finger, ``<name>_right_slide`` the +x finger;
    each joint reads that pad's distance from the TCP, range ``[0, stroke/2]``). A fixed
    tendon ``<name>_opening`` (the sum of both joints) is the gap between the pads; one
    position actuator ``<name>_fingers`` drives it (control = opening in metres,
    ``ctrlrange [0, stroke]``) with ``forcerange +-force``: a tendon force f presses
    each pad with f, so a pad squeezes an object with exactly ``force`` once the servo
    saturates. Physics parameters and why:

    - servo gain kp = force / 1 mm: the drive saturates 1 mm away from its set-point,
      so the pads press with ``force`` on anything thicker than the set-point + 1 mm;
    - drive damping 2 * force / speed on each finger joint: a saturated, unobstructed
      closing runs at ``speed``, so stepping the control from open to closed is safe
      (the servo's own damping would be clipped by the force limit);
    - reflected drive inertia (armature) 1 ms x that damping on each finger (1.4 kg for
      the Franka preset): MuJoCo integrates joint damping implicitly but its constraint
      solver does not account for it, and damping far above inertia / timestep makes the pad
      contacts soft and ringing (with 0.05 kg the Franka grip force swung between 10
      and 105 N instead of settling at 70 N); at this ratio it settles within ~30 ms
      (first peak ~1.2 x force) at a 2 ms step;
    - an equality ``<name>_sync`` keeps the fingers symmetric about the TCP, like the
      mechanical coupling of real grippers (it centres an object that one pad touches
      first);
    - pads (geoms ``<name>_left_pad``, ``<name>_right_pad``) are stiff (solref 4 ms,
      solimp 0.95-0.99) and have contact priority 1, so their contacts take the pads'
      friction, solref and solimp instead of a mix with the object's (MuJoCo 4.1 removed
      the per-geom ``solmix`` weight the pads used before; priority means the same on
      every MuJoCo version and in MJX and MuJoCo Warp), so they sink
      well under a millimetre into what they grip at full force; condim 4 adds
      torsional friction (0.005 m) so a held object does not spin about the jaw axis.
    """

    stroke: float = 0.085
    force: float = 100.0
    pad: tuple = (0.03, 0.02, 0.008)
    finger_length: float = 0.06
    finger_thickness: float = 0.008
    pad_friction: float = 1.0
    speed: float = 0.1
    mass: float = 0.9
    palm: tuple | None = None

    # Mass of each finger (kg); servo band (m); drive inertia per drive damping (s).
    _FINGER_MASS = 0.05
    _SERVO_BAND = 0.001
    _ARMATURE_TIME = 0.001

    def __post_init__(self):
        for name in ("stroke", "force", "finger_length", "finger_thickness", "pad_friction", "speed", "mass"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        object.__setattr__(self, "pad", _positive_triple("pad", self.pad, "length, width, thickness"))
        if self.palm is not None:
            object.__setattr__(self, "palm", _positive_triple("palm", self.palm, "x, y, z"))
        if self.finger_length < self.pad[0]:
            fail("finger_length", f"at least the pad length {self.pad[0]:g} m", repr(self.finger_length))
        if self.mass <= 2 * self._FINGER_MASS:
            fail("mass", f"more than the two fingers' {2 * self._FINGER_MASS:g} kg", repr(self.mass))

    # ------------------------------------------------------------------ presets
    @classmethod
    def franka(cls, *, force: float = 70.0, speed: float = 0.1, **overrides) -> "ParallelJaw":
        """The Franka Hand (Franka Emika / Franka Robotics, the Panda's and FR3's gripper).

        Datasheet ("Franka Emika Panda - Datasheet"; "Franka Research 3 - Product
        Manual", technical data of the Hand): stroke 80 mm (each finger 40 mm), grasping
        force 70 N continuous and 140 N maximum, speed 50 mm/s per finger (0.1 m/s of
        opening), mass about 0.73 kg. Flange to TCP 103.4 mm, of which 58.4 mm is the
        housing up to the finger base (libfranka's default end-effector frame and the
        Hand's URDF). Fingertip pads about 17 x 17 mm, centred 44.5 mm along the
        53 mm finger (the exchangeable standard fingertips; the Hand's published
        URDF / MuJoCo Menagerie ``franka_emika_panda`` model). Housing about
        204 x 63 mm; these last values are approximate.

        Args:
          force: grip force in newtons, up to the datasheet's 140 N maximum.
          speed: closing speed in m/s of the opening, up to 0.1.
          overrides: any other :class:`ParallelJaw` field.

        Raises:
          ValueError: naming ``force``, ``speed`` or an unknown argument.
        """
        src = "Franka Hand datasheet: 70 N continuous, 140 N maximum"
        preset = dict(stroke=0.08, force=_in_range("force", force, None, 140.0, "N", src),
                      speed=_in_range("speed", speed, None, 0.1, "m/s", "Franka Hand: 50 mm/s per finger"),
                      pad=(0.017, 0.017, 0.008), finger_length=0.053, finger_thickness=0.008, mass=0.73,
                      palm=(0.204, 0.063, 0.0584))
        return _overrides(cls, preset, overrides)

    @classmethod
    def franka_acronym(cls, **overrides) -> "ParallelJaw":
        """The Franka Hand with the fingers of ACRONYM's collision model
        (``data/franka_gripper_collision_mesh.stl`` of ``github.com/NVlabs/acronym``, the gripper
        its FleX labels were made with): each finger one flat block from the housing (58.5 mm from
        the flange) to the tip (112.2 mm), 21 mm across and 26.5 mm thick, its whole inner face the
        contact surface, where the standard fingertips of :meth:`franka` touch with a 17 x 17 mm pad
        at the tip. Otherwise :meth:`franka`'s (``overrides`` as there)."""
        fingers = dict(pad=(0.0537, 0.021, 0.008), finger_length=0.0537, finger_thickness=0.0185)
        return cls.franka(**{**fingers, **overrides})

    @classmethod
    def robotiq_2f85(cls, *, force: float = 235.0, speed: float = 0.15, **overrides) -> "ParallelJaw":
        """The Robotiq 2F-85 adaptive gripper, in its parallel (fingertip) grip.

        Datasheet ("2F-85 & 2F-140 Instruction Manual", section 6.1 Specifications):
        stroke 85 mm, grip force 20 to 235 N, closing speed 20 to 150 mm/s, mass
        0.925 kg. Silicone fingertip pads 22 mm wide and 37.5 mm long (two 18.75 mm
        pads in the MuJoCo Menagerie ``robotiq_2f85`` model built from Robotiq's CAD),
        8 mm thick. The linkage is modelled as straight fingers reaching about 60 mm
        beyond a housing of about 149 x 75 x 100 mm (approximate, from the drawings);
        the real fingertips also move a few millimetres along the approach while they
        close, which this model leaves out.

        Args:
          force: grip force in newtons, 20 to 235.
          speed: closing speed in m/s, 0.02 to 0.15.
          overrides: any other :class:`ParallelJaw` field.

        Raises:
          ValueError: naming ``force``, ``speed`` or an unknown argument.
        """
        src = "Robotiq 2F-85 datasheet"
        preset = dict(stroke=0.085, force=_in_range("force", force, 20.0, 235.0, "N", src),
                      speed=_in_range("speed", speed, 0.02, 0.15, "m/s", src),
                      pad=(0.0375, 0.022, 0.008), finger_length=0.06, finger_thickness=0.01, mass=0.925,
                      palm=(0.149, 0.075, 0.1))
        return _overrides(cls, preset, overrides)

    # ------------------------------------------------------------- derived
    @property
    def palm_size(self) -> tuple[float, float, float]:
        """(x, y, z) housing size in metres (``palm`` or derived from stroke and pads)."""
        if self.palm is not None:
            return self.palm
        t = self.pad[2] + self.finger_thickness
        return (self.stroke + 2 * t + 0.02, max(self.pad[1] + 0.02, 0.05), 0.08)

    @property
    def flange_to_tcp(self) -> float:
        """Metres from the back of the housing (the flange) to the TCP along the approach: the
        housing, the finger and back to the pad's centre (the pad sits at the fingertip). The
        ``tcp_offset`` that places this model's flange at a dataset's hand pose
        (:meth:`mjxgrasp.GraspSet.from_poses`)."""
        return self.palm_size[2] + self.finger_length - self.pad[0] / 2

    @property
    def kp(self) -> float:
        """Servo gain of the opening actuator in N/m (``force`` / 1 mm)."""
        return self.force / self._SERVO_BAND

    @property
    def finger_damping(self) -> float:
        """Drive damping of each finger joint in N s/m (``2 * force / speed``)."""
        return 2.0 * self.force / self.speed

    @property
    def finger_armature(self) -> float:
        """Reflected drive inertia of each finger joint in kg (1 ms x :attr:`finger_damping`)."""
        return self._ARMATURE_TIME * self.finger_damping

    def mjcf(self, name: str = "gripper", *, pos=(0.0, 0.0, 0.3), quat=(0.0, 1.0, 0.0, 0.0),
             opening: float | None = None) -> MjcfFragment:
        """The jaw's MJCF fragment.

        Args:
          name: prefix of every MJCF name (letters, digits, underscores).
          pos: initial TCP position in metres (world frame), for target and wrist alike.
          quat: initial TCP orientation (w, x, y, z); the default points the approach
            (z) straight down, closing along world x.
          opening: initial gap between the pads in metres (default: ``stroke``, open);
            set the actuator's control to the same value to hold it.

        Returns:
          An :class:`MjcfFragment`. Bodies ``<name>_target`` (mocap), ``<name>_wrist``
          (free joint ``<name>_free``, site ``<name>_tcp``, housing geom ``<name>_palm``),
          ``<name>_left_finger`` / ``<name>_right_finger`` (slide joints
          ``<name>_left_slide`` / ``<name>_right_slide``, geoms ``<name>_left_link``,
          ``<name>_left_pad``, ..., sites ``<name>_left_pad`` ... at the pad centres);
          tendon ``<name>_opening``; equalities ``<name>_weld``, ``<name>_sync``;
          actuator ``<name>_fingers``; sensors ``<name>_opening`` (gap, m) and
          ``<name>_grip_force`` (actuator force, N; negative when squeezing).
        """
        name = _check_name(name)
        p, q = _check_pose(pos, quat)
        if opening is None:
            opening = self.stroke
        elif (isinstance(opening, bool) or not isinstance(opening, numbers.Real) or not math.isfinite(opening)
              or not 0 <= opening <= self.stroke):
            fail("opening", f"a number from 0 to stroke = {self.stroke:g} m", repr(opening))
        opening = float(opening)
        pl, pw, pt = self.pad
        ft = self.finger_thickness
        z_tip, z_palm = 0.5 * pl, 0.5 * pl - self.finger_length
        px, py, pz = self.palm_size
        half = 0.5 * self.stroke
        palm_mass = self.mass - 2 * self._FINGER_MASS
        target, wrist = _floating_base(name, p, q, f"gripper {_f(self.mass)} kg; TCP = between the pad centres, "
                                                   "z = approach, x = closing")
        lines = [target, wrist,
                 f'  <geom name="{name}_palm" type="box" size="{_v(px / 2, py / 2, pz / 2)}" '
                 f'pos="{_v(0, 0, z_palm - pz / 2)}" mass="{_f(palm_mass)}" rgba="0.55 0.57 0.6 1"/>']
        for side, sign in (("left", -1.0), ("right", 1.0)):
            lines += [
                f'  <body name="{name}_{side}_finger" pos="{_v(sign * 0.5 * opening, 0, 0)}" gravcomp="1">',
                f'    <joint name="{name}_{side}_slide" class="{name}_finger" axis="{_v(sign, 0, 0)}" '
                f'range="{_v(0, half)}" ref="{_f(0.5 * opening)}"/>',
                f'    <geom name="{name}_{side}_link" type="box" size="{_v(ft / 2, pw / 2, self.finger_length / 2)}" '
                f'pos="{_v(sign * (pt + ft / 2), 0, (z_tip + z_palm) / 2)}" mass="{_f(self._FINGER_MASS)}" '
                f'rgba="0.4 0.42 0.45 1"/>',
                f'    <geom name="{name}_{side}_pad" class="{name}_pad" size="{_v(pt / 2, pw / 2, pl / 2)}" '
                f'pos="{_v(sign * pt / 2, 0, 0)}"/>',
                f'    <site name="{name}_{side}_pad" pos="0 0 0" size="0.003" group="4"/>',
                "  </body>",
            ]
        lines.append("</body>")
        default = (f'<default class="{name}_finger">\n'
                   f'  <joint type="slide" damping="{_f(self.finger_damping)}" '
                   f'armature="{_f(self.finger_armature)}"/>\n'
                   f'</default>\n'
                   f'<default class="{name}_pad">\n'
                   f'  <geom type="box" mass="0" friction="{_f(self.pad_friction)} 0.005 0.0001" condim="4" '
                   f'solref="0.004 1" solimp="0.95 0.99 0.001" priority="1" rgba="0.12 0.12 0.12 1"/>\n'
                   f'</default>')
        names = {**_base_names(name), "palm": f"{name}_palm", "tendon": f"{name}_opening",
                 "actuator": f"{name}_fingers", "sync": f"{name}_sync",
                 "opening_sensor": f"{name}_opening", "force_sensor": f"{name}_grip_force"}
        for side in ("left", "right"):
            names.update({f"{side}_finger": f"{name}_{side}_finger", f"{side}_joint": f"{name}_{side}_slide",
                          f"{side}_pad": f"{name}_{side}_pad", f"{side}_link": f"{name}_{side}_link",
                          f"{side}_pad_site": f"{name}_{side}_pad"})
        return MjcfFragment(
            name=name,
            default=default,
            worldbody="\n".join(lines),
            contact=f'<exclude body1="{name}_left_finger" body2="{name}_right_finger"/>',
            tendon=(f'<fixed name="{name}_opening">\n'
                    f'  <joint joint="{name}_left_slide" coef="1"/>\n'
                    f'  <joint joint="{name}_right_slide" coef="1"/>\n'
                    f'</fixed>'),
            equality="\n".join([_weld(name),
                                f'<joint name="{name}_sync" joint1="{name}_left_slide" joint2="{name}_right_slide" '
                                f'polycoef="0 1 0 0 0" solref="0.01 1"/>']),
            actuator=(f'<position name="{name}_fingers" tendon="{name}_opening" kp="{_f(self.kp)}" '
                      f'ctrlrange="{_v(0, self.stroke)}" forcerange="{_v(-self.force, self.force)}"/>'),
            sensor=(f'<tendonpos name="{name}_opening" tendon="{name}_opening"/>\n'
                    f'<actuatorfrc name="{name}_grip_force" actuator="{name}_fingers"/>'),
            names=names,
        )

    def standalone_mjcf(self, name: str = "gripper") -> str:
        """A complete model: this jaw, open, 0.3 m above a floor, pointing down. Loads in plain MuJoCo."""
        doc = mjcf_document(self.mjcf(name), model="mjxgrasp_parallel_jaw", comment=(
            f"Parallel-jaw gripper generated by mjxgrasp.ParallelJaw(stroke={self.stroke:g}, force={self.force:g}) "
            "(mjxgrasp.grippers.write_standalone_scenes); do not edit by hand.\n"
            f"Drive it by moving the mocap body {name}_target; control {name}_fingers = opening in metres\n"
            "(keyframe 'open' holds it open); view: python -m mujoco.viewer --mjcf=scenes/parallel_jaw.xml"))
        # Start open and hold open: a keyframe with the actuator's control at the stroke.
        key = f'  <keyframe>\n    <key name="open" ctrl="{_f(self.stroke)}"/>\n  </keyframe>\n'
        return doc.replace("</mujoco>\n", key + "</mujoco>\n")


def write_standalone_scenes(directory=None) -> list:
    """Write ``parallel_jaw.xml`` and ``suction_gripper.xml`` (default parameters) to ``directory``.

    Args:
      directory: target folder; default the packaged ``mjxgrasp.scenes`` folder.

    Returns:
      The paths written.
    """
    from pathlib import Path

    if directory is None:
        from importlib import resources
        directory = resources.files("mjxgrasp.scenes")
    directory = Path(str(directory))
    out = []
    for fname, text in (("parallel_jaw.xml", ParallelJaw().standalone_mjcf()),
                        ("suction_gripper.xml", SuctionCup().standalone_mjcf())):
        path = directory / fname
        write_text(path, text)
        out.append(path)
    return out


def check_gripper(gripper) -> None:
    """Raise a ValueError naming ``gripper`` unless it is a :class:`ParallelJaw` or :class:`SuctionCup`."""
    if not isinstance(gripper, (ParallelJaw, SuctionCup)):
        fail("gripper", "an mjxgrasp.ParallelJaw or mjxgrasp.SuctionCup", type(gripper).__name__)
