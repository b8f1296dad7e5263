"""When a suction cup's lip seals: the ring criterion both trial engines apply, and an analytic
seal model to check them against.

Source: the compliant suction contact model of Mahler et al., "Dex-Net 3.0: Computing Robust
Vacuum Suction Grasp Targets in Point Clouds using a New Analytic Model and Deep Learning"
(ICRA 2018, Sec. IV-A). The cup is a quasi-static spring system: a ring of ``n`` points on
the lip circle joined by *perimeter* springs, each joined to the cup's apex by a *cone*
spring. A seal forms where the ring can be brought onto the surface, i.e. (1) the contact
ring (the rim points moved along the cup's axis onto the surface) lies on the object with
no hole or edge inside it, (2) no spring deforms beyond what the cup's material allows, and
(3) the cup's cone does not run into the object on the way. Here, with the parameters of
:class:`mjxgrasp.SuctionCup`:

- **cone springs** (the bellows' stroke and tilt): the lip ring as a whole moves back along
  the tool axis (``lip_travel``) and tilts about the lip centre by up to
  :attr:`~mjxgrasp.SuctionCup.tilt_limit`; what is left, each rim point's distance from that
  (tilted) lip plane to the surface, the *gap*, must be within the lip's own flexion
  ``lip_tolerance`` (:func:`ring_seals`);
- **perimeter springs**: the contact ring's segment between two neighbouring rim points must
  not stretch by more than ``max_stretch`` (:func:`perimeter_stretch`): a lip can flex over a
  smooth curve but not span a sharp step;
- **the cone / the cup's face**: the lip plane sits where the cup's solid face (the lip
  disc) first meets the surface, so a surface bulging into the cup (a small sphere) lifts
  the rim off it.

Both trial engines apply :func:`ring_seals` to the rim gaps they ray-cast from the lip site's
simulated pose, so in simulation the lip's tilt comes from the physics of the press (the
bellows' hinges of :meth:`mjxgrasp.SuctionCup.mjcf`). :func:`analytic_seal` asks the same
question without simulating: it searches the lip tilts the bellows allows for one that seals
(quasi-static, as Dex-Net 3.0). ``tests/test_seal_model.py`` holds the two to the same answer
on known surfaces (flat faces at several angles, spheres and cylinders of several radii, a
90-degree edge, a ridge, a step).

Parameters of the default cup (a 20 mm bellows cup, :class:`mjxgrasp.SuctionCup`): lip radius
10 mm, stroke 5 mm, tilt limit ``atan(5 / 10)`` = 26.6 degrees, lip flexion 3 mm, stretch 10%.
What they give, from the geometry below: a flat face seals up to ``tilt_limit +
atan(lip_tolerance / (2 r))`` = 35.1 degrees from the approach (8.5 degrees for a rigid lip,
``max_tilt = 0``); a sphere or a cylinder across the lip seals down to a radius of
``(r^2 + lip_tolerance^2) / (2 lip_tolerance)`` = 18.2 mm (the face rests on the crown, the
rim hangs ``R - sqrt(R^2 - r^2)`` below it); a ridge of two faces each ``alpha`` off the lip
plane seals up to ``atan(lip_tolerance / r)`` = 16.7 degrees; a step under the ring up to
``0.46 * 2 r sin(pi / n)`` = 1.8 mm (16 rim points); a cup whose rim overhangs an edge never.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..grippers import SuctionCup
from ..kernels import raycast as kr
from ..kernels.suction import tangent_basis

__all__ = ["AnalyticSeal", "analytic_seal", "perimeter_stretch", "ring_seals"]


def perimeter_stretch(gaps, radius: float, xp=np):
    """(...,) largest relative stretch of a perimeter spring of the contact ring.

    Args:
      gaps: (..., n) signed distance from the lip plane to the surface under each of the n
        rim points, in order round the ring (:func:`mjxgrasp.trials.vacuum.seal_gaps`), m;
        non-finite where a ray misses.
      radius: lip radius, m.
      xp: ``numpy`` or ``jax.numpy``.

    The segment between neighbours ``i`` and ``i + 1`` has rest length ``c = 2 r sin(pi / n)``
    and, on the surface, length ``sqrt(c^2 + (g_{i+1} - g_i)^2)``; inf where a gap is not finite.
    """
    n = gaps.shape[-1]
    chord = 2.0 * radius * np.sin(np.pi / n)
    finite = xp.all(xp.isfinite(gaps), axis=-1)
    g = xp.where(finite[..., None], gaps, 0.0)
    step = g - xp.roll(g, -1, axis=-1)
    stretch = xp.max(xp.sqrt(chord * chord + step * step), axis=-1) / chord - 1.0
    return xp.where(finite, stretch, xp.inf)


def ring_seals(gaps, cup: SuctionCup, xp=np):
    """(...,) bool: the lip seals with these rim gaps (..., n): every rim point within the lip's
    flexion (``|gap| <= lip_tolerance``) and no perimeter spring stretched past ``max_stretch``."""
    flexes = xp.all(xp.abs(gaps) <= cup.lip_tolerance, axis=-1)
    return flexes & (perimeter_stretch(gaps, cup.radius, xp) <= cup.max_stretch)


class AnalyticSeal(NamedTuple):
    """The analytic model's answer for one cup placement.

    Attributes:
      seals: whether some lip tilt within the bellows' limit seals.
      tilt: radians, the smallest such tilt (else the tilt with the smallest largest gap).
      gaps: (n_rim,) rim gaps at that tilt, m (inf: the ray misses the target).
      stretch: the largest perimeter-spring stretch at that tilt.
    """

    seals: bool
    tilt: float
    gaps: np.ndarray
    stretch: float


#: Tilt steps from 0 to the limit, and azimuths, that :func:`analytic_seal` tries.
N_TILTS, N_AZIMUTHS = 12, 32
#: Rings of sample points on the lip's face (besides the rim and the centre).
_FACE_RINGS = (1 / 3, 2 / 3)


def _face_samples(n_rim: int) -> np.ndarray:
    """(S, 2) points of the lip face in units of its radius: the n_rim rim points first (in
    the order of :func:`mjxgrasp.trials.vacuum.rim_rays`), then inner rings and the centre."""
    rim = np.linspace(0.0, 2 * np.pi, n_rim, endpoint=False)
    parts = [np.stack([np.cos(rim), np.sin(rim)], 1)]
    for f in _FACE_RINGS:
        k = max(6, int(round(n_rim * f)))
        a = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
        parts.append(f * np.stack([np.cos(a), np.sin(a)], 1))
    parts.append(np.zeros((1, 2)))
    return np.concatenate(parts)


@partial(jax.jit, static_argnames=("n_rim",))
def _tilted_gaps(prims, meshes, geom_object, target, point, approach, radius, tilts, azimuths, n_rim: int):
    """Rim gaps (K, n_rim) of the lip tilted by each (tilt, azimuth) pair (K,) about its centre
    ``point``, its plane moved along its axis to where its face first meets the surface."""
    approach = approach / jnp.linalg.norm(approach)
    u, v = tangent_basis(approach)
    face = jnp.asarray(_face_samples(n_rim), jnp.float32) * radius
    reach = 4.0 * radius

    def one(tilt, azimuth):
        side = jnp.cos(azimuth) * u + jnp.sin(azimuth) * v
        axis = jnp.cos(tilt) * approach + jnp.sin(tilt) * side
        e1, e2 = tangent_basis(axis)
        origins = point + face[:, :1] * e1 + face[:, 1:] * e2 - reach * axis
        t, gid = jax.vmap(lambda o: tuple(x[0] for x in kr.cast(o, axis[None], prims, meshes)))(origins)
        t = jnp.where(geom_object[jnp.maximum(gid, 0)] == target, t, jnp.where(gid >= 0, -jnp.inf, jnp.inf))
        first = jnp.min(jnp.where(jnp.isfinite(t), t, jnp.inf))        # the face's first contact
        return jnp.where(jnp.isneginf(t[:n_rim]), jnp.inf, t[:n_rim] - first)

    return jax.vmap(one)(tilts, azimuths)


def analytic_seal(scene, point, approach, cup: SuctionCup, target: int, *, n_rim: int = 16) -> AnalyticSeal:
    """Whether the cup seals on object ``target`` of ``scene`` at ``point`` (quasi-static, no simulation).

    The lip's centre is at ``point`` (the grasp point, world frame, m) and the tool axis along
    ``approach`` (into the surface). For every tilt the bellows allows (``N_TILTS`` steps up to
    :attr:`~mjxgrasp.SuctionCup.tilt_limit`, ``N_AZIMUTHS`` directions) the lip plane is moved
    along its axis until its face (rim, two inner rings and the centre) first meets the
    surface; the rim gaps from that plane must pass :func:`ring_seals`, with every rim ray
    meeting ``target`` first (another object or the support in front of it: no seal). The
    scene's objects are at their (settled) poses.
    """
    geometry = scene.geometry
    from ..world.render import place

    prims, meshes = place(geometry.arrays, jnp.asarray(scene.object_poses(), jnp.float32))
    steps = np.linspace(0.0, cup.tilt_limit, N_TILTS + 1)[1:] if cup.tilt_limit > 0 else np.zeros(0)
    tilts = np.r_[0.0, np.repeat(steps, N_AZIMUTHS)]
    azimuths = np.r_[0.0, np.tile(np.linspace(0.0, 2 * np.pi, N_AZIMUTHS, endpoint=False), len(steps))]
    gaps = np.asarray(_tilted_gaps(prims, meshes, jnp.asarray(geometry.geom_object), int(target),
                                   jnp.asarray(point, jnp.float32), jnp.asarray(approach, jnp.float32),
                                   jnp.float32(cup.radius), jnp.asarray(tilts, jnp.float32),
                                   jnp.asarray(azimuths, jnp.float32), n_rim=n_rim), np.float64)
    ok = ring_seals(gaps, cup)
    largest = np.max(np.abs(gaps), axis=1)
    best = int(np.argmax(ok)) if ok.any() else int(np.argmin(largest))
    return AnalyticSeal(bool(ok.any()), float(tilts[best]), gaps[best],
                        float(perimeter_stretch(gaps[best], cup.radius)))
