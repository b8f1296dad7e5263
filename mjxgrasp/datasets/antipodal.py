"""Whether a jaw grasp can hold a rigid object by Coulomb friction: a check of the pads' contacts.

Flat pads squeezing along x hold a rigid object, with no other load, where each pad's push along
x lies inside its contact's friction cone: the surface normal there within ``atan(friction)`` of
x (the antipodal condition of two-finger grasps, Nguyen 1988, for a squeeze along the closing
line). The friction a contact needs is the tangent of the angle between x and the cone its
surface normals span: 0 on a face square to the pad or where the pad's face meets an object's
edge or corner (their normal cones hold x), ``tan(theta)`` where the pad's border meets a wall at
``theta`` to it (a cylinder whose axis passes beside the pad). It depends on neither the grip
force nor the mass: a contact that needs more than the friction slides, however hard the pads
press, and one that needs less holds, however light the load.

A contact that slides pushes the object sideways, along its normal's part in the pad's plane:
out of the pads (the cylinder beside the pad: the grasp fails), or, where the pad's border only
grazes a wall nearly parallel to the closing line, a fraction of a millimetre, after which the pad
meets what lies behind. :func:`contact_check` follows that quasi-statically: it finds each side's
contact patch, slides the object while a contact needs more than ``friction``, and reports the
friction the contacts need where it comes to rest (inf where it slides out of a pad's footprint).

Contact patches come from the object's surface (points sampled with their face normals,
:func:`trimesh.sample.sample_surface`): the points inside a pad's footprint (its length along z and
width along y, centred on the TCP, swept along x across the opening) within ``depth`` of the
surface's extreme along x on that side, i.e. what a pad touches once it has pressed ``depth``
into the surface. Free to translate along x while it closes (as in the FleX-like protocol), the
object meets both pads at these patches wherever it started between them. Rotations, torsional
friction and dynamics (the close's speed, the shake) are left out.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from ..rotations import quat_to_matrix

__all__ = ["ContactCheck", "contact_check"]


def _surface(vertices: np.ndarray, faces: np.ndarray, spacing: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) points about ``spacing`` apart on the surface and (P, 3) their unit face normals."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces), process=False)
    count = int(np.ceil(mesh.area / spacing ** 2))
    points, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points), np.asarray(mesh.face_normals)[face]


def _patch(x: np.ndarray, side: int, depth: float, limit: int) -> np.ndarray:
    """Indices into ``x`` of the points within ``depth`` of the extreme on ``side`` (-1: min, +1: max),
    at most ``limit`` of them (evenly strided)."""
    extreme = x.max() if side > 0 else x.min()
    idx = np.flatnonzero(np.abs(x - extreme) <= depth)
    return idx[:: max(1, len(idx) // limit)][:limit]


def _cone_friction(normals: np.ndarray, side: int) -> float:
    """The friction a contact needs to take a push along x: ``tan`` of the angle between x and the
    cone the outward surface normals (K, 3) of a patch facing the pad on ``side`` (-1: the pad at
    -x, +1: at +x) span (0 where x is inside it: a pad's face on an
    object's edge or corner, or on a face square to it).

    The normals facing x, divided by their x components, are points ``(ny, nz) / nx`` of the plane
    x = 1, where the cone is their convex hull and a direction's tangent of angle to x is its
    distance from the origin: so the answer is the hull's distance from the origin, 0 where the
    origin is inside (no angular gap of pi or more between the points around it)."""
    n = side * normals                                                         # facing the pad: n_x > 0
    n = n[n[:, 0] > 1e-9]
    if len(n) == 0:
        return float("inf")
    g = n[:, 1:] / n[:, :1]                                                    # (K, 2)
    angles = np.sort(np.arctan2(g[:, 1], g[:, 0]))
    gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
    if len(g) >= 3 and gaps.max() < np.pi:
        return 0.0
    a, b = g[:, None, :], g[None, :, :]                                        # every segment between two points
    ab = b - a
    t = np.clip(-np.sum(a * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-30), 0.0, 1.0)
    return float(np.linalg.norm(a + t[..., None] * ab, axis=2).min())


class ContactCheck(NamedTuple):
    """Per grasp (N,): ``needed`` friction coefficient where the object comes to rest (inf: it slid
    out of a pad; NaN: a pad's footprint meets no surface, the grasp closes on air or one side),
    ``shift`` metres it slid sideways to get there."""

    needed: np.ndarray
    shift: np.ndarray

    def holds(self, friction: float) -> np.ndarray:
        """(N,) bool: the contacts need at most ``friction``."""
        return self.needed <= friction


def _patches(local: np.ndarray, half: np.ndarray, depth: float, limit: int):
    """The (left, right) patches' point indices into ``local`` (P, 3), or None where either side
    meets nothing (fewer than two points in the footprint, or one sheet only)."""
    inside = np.flatnonzero(np.all(np.abs(local) <= half, axis=1))
    if len(inside) < 2 or np.ptp(local[inside, 0]) <= depth:
        return None
    return tuple(inside[_patch(local[inside, 0], side, depth, limit)] for side in (-1, 1))


def _settle(local: np.ndarray, facing: np.ndarray, half: np.ndarray, friction: float, depth: float, step: float,
            reach: float, limit: int) -> tuple[float, float]:
    """Slide the object (points ``local`` (P, 3) in the grasp frame, outward normals ``facing``) in
    the pads' plane while a contact needs more than ``friction``: (the friction needed where it
    rests, metres slid). inf: it slid out of a pad, or ``reach`` away, or did not come to rest
    within a path of ``2 reach``; NaN: a pad meets nothing where it started."""
    offset = np.zeros(3)
    for _ in range(int(np.ceil(2 * reach / step))):
        patches = _patches(local + offset, half, depth, limit)
        if patches is None:
            return (np.inf if offset.any() else np.nan), float(np.linalg.norm(offset))
        need = [_cone_friction(facing[idx], side) for idx, side in zip(patches, (-1, 1))]
        if max(need) <= friction:
            return max(need), float(np.linalg.norm(offset))
        push = sum(-facing[idx].mean(axis=0) for idx, n in zip(patches, need) if n > friction)   # inward normals
        lateral = np.array([0.0, push[1], push[2]])
        if np.linalg.norm(lateral) < 1e-9 or np.linalg.norm(offset) >= reach:
            break                                                      # pushed straight along x, or gone
        offset += step * lateral / np.linalg.norm(lateral)
    return np.inf, float(np.linalg.norm(offset))


def contact_check(mesh_vertices: np.ndarray, mesh_faces: np.ndarray, body_pose: np.ndarray, grasps: GraspSet,
                  opening: float, pad: tuple, friction: float, *, depth: float = 0.001, spacing: float = 0.001,
                  step: float = 0.00025, patch_points: int = 150, seed: int = 0) -> ContactCheck:
    """The contacts each jaw grasp's pads make, after sliding off those that need more than
    ``friction`` (module docstring).

    Args:
      mesh_vertices, mesh_faces: the object's closed surface in its body frame, metres
        (:class:`mjxgrasp.world.objects.MeshGeometry`; normals from the faces' winding).
      body_pose: (7,) the body's world pose (position, quaternion w, x, y, z).
      grasps: N grasps in the world frame (x closing, y across the jaw, z approach).
      opening: the jaw's full opening, metres: the footprint spans TCP +- opening / 2 along x.
      pad: (length along z, width along y) of a pad, metres, centred on the TCP.
      friction: the contacts' Coulomb coefficient (> 0).
      depth: metres a pad presses into the surface: the contact patch's thickness.
      spacing: metres between the sampled surface points (the patches' resolution).
      step: metres the object slides per iteration.
      patch_points: the most points of a patch used.
      seed: the surface sampling's seed.
    """
    for name, value in (("opening", opening), ("friction", friction), ("depth", depth), ("spacing", spacing),
                        ("step", step)):
        if not np.isfinite(value) or value <= 0:
            fail(name, "a positive number", repr(value))
    if len(pad) < 2 or min(pad[:2]) <= 0:
        fail("pad", "(length, width) in metres, both positive", repr(pad))
    body_pose = np.asarray(body_pose, np.float64)
    rot = quat_to_matrix(body_pose[3:])
    points, normals = _surface(mesh_vertices, mesh_faces, spacing, seed)
    points, normals = points @ rot.T + body_pose[:3], normals @ rot.T
    half = np.array([opening / 2.0, pad[1] / 2.0, pad[0] / 2.0])
    reach = 2.0 * np.linalg.norm(half[1:])                    # the farthest a slide can go and still touch a pad
    needed, shift = np.full(len(grasps), np.nan), np.zeros(len(grasps))
    for i, (tcp, frame) in enumerate(zip(grasps.position, grasps.rotation.astype(np.float64))):
        local = (points - tcp) @ frame                                    # (P, 3) in the grasp's x, y, z
        near = np.all(np.abs(local) <= half + [0.0, reach, reach], axis=1)
        needed[i], shift[i] = _settle(local[near], normals[near] @ frame, half, friction, depth, step, reach,
                                      patch_points)
    return ContactCheck(needed, shift)
