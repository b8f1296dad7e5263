"""``mg.evaluate``: label grasps by simulated trials on either engine, with optional robustness copies.

The trial is :mod:`mjxgrasp.trials.protocol`; the engines are :mod:`mjxgrasp.trials.mjx_engine` (MJX,
``jax.vmap`` over trials, any JAX device) and :mod:`mjxgrasp.trials.mujoco_engine` (MuJoCo C on
CPU cores, the reference). Both take the same inputs and apply the same rules, so they give
the same labels (up to float32 against float64 at the physical limits).

Robustness (:class:`Perturbation`): every trial gets K perturbed copies in the same batch
(the grasp pose jittered, and the friction, the object masses and the vacuum scaled by
random factors); ``Outcomes.robustness`` is the fraction of copies held. The draws come from
``numpy.random.default_rng(seed)``, on the host, so both engines see the same copies and the
same seed gives the same labels (bitwise on the C engine).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._checks import fail, int_at_least, nonnegative_int
from ..grasps import GraspSet
from ..outcomes import Outcomes
from .protocol import TrialConfig
from .trace import check_record

__all__ = ["BACKENDS", "Perturbation", "default_backend", "evaluate", "nominal_outcomes", "with_copies"]

BACKENDS = ("mjx", "mujoco")


def default_backend() -> str:
    """The engine ``backend=None`` picks: "mjx" where JAX's default device is an accelerator (GPU,
    TPU), "mujoco" (MuJoCo C on every core) where it is the CPU, on which MuJoCo C is tens of
    times faster than MJX (BENCHMARKS.md). The CLI's ``--backend auto`` is the same choice."""
    import jax

    return "mujoco" if jax.default_backend() == "cpu" else "mjx"


def _fraction(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 1:
        fail(name, "a number in [0, 1)", repr(value))
    return float(value)


@dataclass(frozen=True)
class Perturbation:
    """K perturbed copies of every trial.

    Attributes:
      n: copies per trial (K >= 1).
      pose: (translation, rotation): standard deviations of an isotropic Gaussian offset of
        the TCP position (metres) and of an isotropic Gaussian rotation vector applied to the
        gripper frame (radians). Default 5 mm and 0.05 rad (3 degrees): the pose error of a
        calibrated depth camera and arm.
      friction: factor range: every geom's sliding friction is multiplied by a factor drawn
        uniformly from [1 - friction, 1 + friction].
      mass: the same for the mass and inertia of every object.
      vacuum: the same for the cup's vacuum pull (ignored for jaws).
    """

    n: int = 8
    pose: tuple = (0.005, 0.05)
    friction: float = 0.2
    mass: float = 0.2
    vacuum: float = 0.1

    def __post_init__(self):
        int_at_least("n", self.n, 1)
        pose = tuple(self.pose) if np.ndim(self.pose) == 1 and len(self.pose) == 2 else None
        if pose is None or not all(isinstance(p, numbers.Real) and not isinstance(p, (bool, np.bool_)) and 0 <= p < np.inf
                                   for p in pose):
            fail("pose", "(translation std in m, rotation std in rad), both finite and >= 0", repr(self.pose))
        object.__setattr__(self, "pose", tuple(float(p) for p in pose))
        for name in ("friction", "mass", "vacuum"):
            object.__setattr__(self, name, _fraction(name, getattr(self, name)))

    def draw(self, grasps: GraspSet, seed: int = 0) -> tuple[GraspSet, np.ndarray]:
        """The copies: a GraspSet of N * K rows (copy k of grasp i at row i * K + k) and their
        (N * K, 3) scales (friction, mass, vacuum); padding rows stay padding."""
        rng = np.random.default_rng(seed)
        n, k = len(grasps), self.n
        shift = rng.normal(0.0, self.pose[0], (n, k, 3))
        rotvec = rng.normal(0.0, self.pose[1], (n, k, 3))
        spans = np.array([self.friction, self.mass, self.vacuum])
        scales = 1.0 + spans * rng.uniform(-1.0, 1.0, (n, k, 3))
        rotation = _rotation_from_vector(rotvec) @ np.repeat(grasps.rotation[:, None].astype(np.float64), k, 1)
        valid = np.repeat(grasps.valid, k)
        copies = GraspSet(position=(grasps.position[:, None] + shift).reshape(-1, 3),
                          approach=rotation[..., 2].reshape(-1, 3), rotation=rotation.reshape(-1, 3, 3),
                          score=np.repeat(np.where(grasps.valid, grasps.score, 0.0), k),
                          uv=np.repeat(grasps.uv, k, 0), valid=valid, frame=grasps.frame)
        return copies, scales.reshape(-1, 3)


def _rotation_from_vector(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations of rotation vectors (..., 3) (Rodrigues)."""
    angle = np.linalg.norm(v, axis=-1)[..., None, None]
    axis = v / np.maximum(angle[..., 0], 1e-12)
    k = np.zeros(v.shape + (3,))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def evaluate(scene, grasps: GraspSet, gripper, *, backend: str | None = None, perturb: Perturbation | None = None,
             seed: int = 0, config: TrialConfig | None = None, object_index: int | None = None,
             batch_size: int | None = None, impl: str | None = None, workers: int | None = None,
             record=None) -> Outcomes:
    """Label every grasp by a simulated trial (approach, close or seal, lift, shake, hold).

    Args:
      scene: a :class:`mjxgrasp.Scene`.
      grasps: N grasps in the world frame (padding rows come back ``invalid: no contact``).
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      backend: "mjx" (MJX on the default JAX device; ``batch_size`` and ``impl`` apply),
        "mujoco" (MuJoCo C on ``workers`` processes, default every core), or None (the
        default): :func:`default_backend`, MJX where JAX has an accelerator, else MuJoCo C.
        An option of the other backend is a ValueError, not silently ignored.
        ``Outcomes.engine`` says which engine ran.
      impl: MJX implementation, "jax" or "warp" (MuJoCo Warp); default "warp" where warp-lang
        is installed, else "jax" (:mod:`mjxgrasp.trials.mjx_engine`).
      perturb: optional :class:`Perturbation`; its copies run in the same batch.
      seed: seed of the perturbation draws (nothing else is random).
      config: the trial (:class:`mjxgrasp.trials.protocol.TrialConfig`); default: the jaw's or the cup's
        default trial (the cup's presses the lip 2 mm onto the surface); a config whose
        ``press`` is None (the default) gets the gripper's press (``TrialConfig.for_gripper``).
      object_index: the object to grasp; default: the one the gripper touches.
      record: optional distinct valid rows of ``grasps`` whose nominal trials the engine records
        step by step while it labels them (:mod:`mjxgrasp.trials.trace`): ``Outcomes.traces``.

    Returns:
      :class:`mjxgrasp.Outcomes` of the N nominal trials; with ``perturb``, ``robustness``
      (N,) and ``copies`` (N * K rows) as well.
    """
    from .mjx_engine import run_trials_mjx
    from .mujoco_engine import run_trials

    if backend is None:
        backend = default_backend()
    if backend not in BACKENDS:
        fail("backend", f"None or one of {BACKENDS}", repr(backend))
    others = {"mjx": {"workers": workers}, "mujoco": {"batch_size": batch_size, "impl": impl}}[backend]
    for name, value in others.items():                  # an option of the other engine would be ignored
        if value is not None:
            fail(name, f"None with backend={backend!r} (it applies to the other backend)", repr(value))
    if perturb is not None and not isinstance(perturb, Perturbation):
        fail("perturb", "None or an mjxgrasp.Perturbation", type(perturb).__name__)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    nonnegative_int("seed", seed)
    batch, scales = with_copies(grasps, perturb, seed)
    common = dict(object_index=object_index, scales=scales, record=check_record(record, grasps))
    if backend == "mjx":
        out = run_trials_mjx(scene, batch, gripper, config, batch_size=batch_size, impl=impl, **common)
    else:
        out = run_trials(scene, batch, gripper, config, workers=workers, **common)
    return nominal_outcomes(out, grasps, perturb)


def with_copies(grasps: GraspSet, perturb: Perturbation | None, seed: int) -> tuple[GraspSet, np.ndarray | None]:
    """The trials :func:`evaluate` runs: the N grasps, then their perturbed copies (``perturb``'s
    draw with ``seed``), and the (N + N K, 3) scales (ones for the grasps themselves); without
    ``perturb`` the grasps and None."""
    if perturb is None:
        return grasps, None
    copies, copy_scales = perturb.draw(grasps, seed)
    return GraspSet.concatenate([grasps, copies]), np.concatenate([np.ones((len(grasps), 3)), copy_scales])


def nominal_outcomes(out: Outcomes, grasps: GraspSet, perturb: Perturbation | None) -> Outcomes:
    """The outcomes of the N nominal trials of :func:`with_copies`' trials ``out``, with their
    robustness and copies where there are copies."""
    if perturb is None:
        return out
    n = len(grasps)
    return out.take(np.arange(n)).with_robustness(out.take(np.arange(n, len(out))), grasps.valid)

