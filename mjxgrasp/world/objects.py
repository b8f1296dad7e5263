"""Objects to grasp: primitives and meshes, with mass, inertia and collision geometry."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .._checks import fail, positive_number
from ..units import check_extent

__all__ = ["Object", "MeshGeometry", "PRIMITIVES", "MESH_AXES"]

# MuJoCo size conventions (metres): what each number of ``Object.size`` means.
PRIMITIVES = {
    "box": ("half_x", "half_y", "half_z"),
    "cylinder": ("radius", "half_height"),
    "sphere": ("radius",),
    "capsule": ("radius", "half_length"),
    "ellipsoid": ("semi_x", "semi_y", "semi_z"),
}
#: Body axes of a mesh object (:meth:`Object.from_mesh`): the file's, or the principal axes of inertia.
MESH_AXES = ("file", "principal")
DEFAULT_DENSITY = 500.0   # kg/m^3, packaged food with air inside (cartons, cups, bottles ~300-1000)
#: CoACD's concavity threshold for ``decompose=True`` (CoACD's own default).
DEFAULT_CONCAVITY = 0.05
#: Most convex pieces a decomposed mesh gets (CoACD's ``max_convex_hull``): every piece is a
#: collision geom of every trial, and a scanned can's recessed lid alone asked for 40 at 0.05.
MAX_CONVEX_PIECES = 16


def _volume(shape: str, size) -> float:
    """Volume in m^3 of a primitive with MuJoCo ``size``."""
    if shape == "box":
        return 8.0 * size[0] * size[1] * size[2]
    if shape == "cylinder":
        return math.pi * size[0] ** 2 * 2.0 * size[1]
    if shape == "sphere":
        return 4.0 / 3.0 * math.pi * size[0] ** 3
    if shape == "capsule":
        return math.pi * size[0] ** 2 * 2.0 * size[1] + 4.0 / 3.0 * math.pi * size[0] ** 3
    return 4.0 / 3.0 * math.pi * size[0] * size[1] * size[2]


@dataclass(frozen=True)
class MeshGeometry:
    """A triangle mesh in the object's body frame (origin = centre of mass; axes: the file's by
    default, or the principal axes, :meth:`Object.from_mesh`).

    Attributes:
      vertices: (V, 3) float64 metres; faces: (F, 3) int32 (the visual surface, also used by
        depth rendering).
      hulls: convex pieces for collision, each (Vi, 3) float64 metres in the body frame, on
        the visual surface. MuJoCo collides meshes as their convex hulls, so a concave object
        needs several pieces to be grasped in its concavities; one piece (the hull) otherwise.
      inertia: (3, 3) inertia tensor in kg m^2 about the centre of mass, in the body axes, for
        the object's mass (diagonal with principal axes).
      volume: m^3 of the solid (the mesh, or its convex hull if the mesh is open).
      file_pose: (4, 4) pose of the body frame in the mesh file's frame, in metres (the
        file's numbers times ``scale``): a body-frame point ``p`` is ``R p + t`` there. Maps
        grasps and poses given in the file's frame (as datasets give them) into the body frame.
    """

    vertices: np.ndarray
    faces: np.ndarray
    hulls: tuple
    inertia: np.ndarray
    volume: float
    file_pose: np.ndarray


@dataclass(frozen=True)
class Object:
    """A rigid object.

    Build with :meth:`box`, :meth:`cylinder`, :meth:`sphere`, :meth:`capsule`,
    :meth:`ellipsoid` or :meth:`from_mesh`.

    Attributes:
      name: unique name in a scene (MJCF body name).
      shape: "box", "cylinder", "sphere", "capsule", "ellipsoid" or "mesh".
      size: MuJoCo geom size of a primitive in metres (see ``PRIMITIVES``); for a mesh the
        half extents of its bounding box in the body frame.
      mass: kg (> 0).
      friction: sliding friction coefficient (> 0), MuJoCo's first friction number.
      rgba: colour.
      mesh: the :class:`MeshGeometry` of a mesh object, else ``None``.
    """

    name: str
    shape: str
    size: tuple
    mass: float
    friction: float = 0.6
    rgba: tuple = (0.85, 0.65, 0.35, 1.0)
    mesh: MeshGeometry | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or not self.name.replace("_", "").isalnum():
            fail("name", "a non-empty name of letters, digits and _", repr(self.name))
        if self.shape not in (*PRIMITIVES, "mesh"):
            fail("shape", f"one of {(*PRIMITIVES, 'mesh')}", repr(self.shape))
        n = len(PRIMITIVES.get(self.shape, (0, 0, 0)))
        size = tuple(float(s) for s in np.atleast_1d(np.asarray(self.size, float)))
        if len(size) != n or not all(np.isfinite(s) and s > 0 for s in size):
            names = ", ".join(PRIMITIVES.get(self.shape, ("half_x", "half_y", "half_z")))
            fail("size", f"{n} positive finite numbers ({names}) in metres for {self.name!r}", repr(self.size))
        check_extent("size", 2 * max(size), repr(self.name), "sizes are metres; millimetres need a scale of 0.001")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "mass", positive_number("mass", self.mass))
        object.__setattr__(self, "friction", positive_number("friction", self.friction))
        if self.shape == "mesh" and self.mesh is None:
            fail("mesh", f"mesh geometry for the mesh object {self.name!r}", None)

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def _primitive(cls, shape, size, name, mass, density, **kw) -> "Object":
        try:
            size = tuple(np.atleast_1d(np.asarray(size, float)))
        except (TypeError, ValueError):
            fail("size", f"numbers in metres ({', '.join(PRIMITIVES[shape])})", repr(size))
        if mass is None:
            density = positive_number("density", density)
            if len(size) == len(PRIMITIVES[shape]) and all(s > 0 for s in size):
                mass = density * _volume(shape, size)
        return cls(name=name or shape, shape=shape, size=size, mass=mass, **kw)

    @classmethod
    def box(cls, half_extents, *, name=None, mass=None, density=DEFAULT_DENSITY, **kw) -> "Object":
        """A box with ``half_extents`` (3,) metres; mass in kg, or from ``density`` (kg/m^3)."""
        return cls._primitive("box", half_extents, name, mass, density, **kw)

    @classmethod
    def cylinder(cls, radius, half_height, *, name=None, mass=None, density=DEFAULT_DENSITY, **kw) -> "Object":
        """A cylinder along the body z axis (metres)."""
        return cls._primitive("cylinder", (radius, half_height), name, mass, density, **kw)

    @classmethod
    def sphere(cls, radius, *, name=None, mass=None, density=DEFAULT_DENSITY, **kw) -> "Object":
        """A sphere (metres)."""
        return cls._primitive("sphere", (radius,), name, mass, density, **kw)

    @classmethod
    def capsule(cls, radius, half_length, *, name=None, mass=None, density=DEFAULT_DENSITY, **kw) -> "Object":
        """A capsule along the body z axis; ``half_length`` of the cylindrical part (metres)."""
        return cls._primitive("capsule", (radius, half_length), name, mass, density, **kw)

    @classmethod
    def ellipsoid(cls, semi_axes, *, name=None, mass=None, density=DEFAULT_DENSITY, **kw) -> "Object":
        """An ellipsoid with ``semi_axes`` (3,) metres."""
        return cls._primitive("ellipsoid", semi_axes, name, mass, density, **kw)

    @classmethod
    def from_mesh(cls, path, *, name=None, scale: float = 1.0, mass: float | None = None,
                  density: float = DEFAULT_DENSITY, decompose: bool = False, axes: str = "file",
                  concavity: float = DEFAULT_CONCAVITY, **kw) -> "Object":
        """An object from a mesh file (OBJ, STL, PLY, GLB, ... through trimesh).

        Units: the file's numbers times ``scale`` are metres (``scale=0.001`` for millimetres);
        an object larger than 2 m is rejected as most likely in millimetres
        (:data:`mjxgrasp.units.MAX_EXTENT`), a file with non-finite vertex coordinates as broken.

        Body frame: its origin is the centre of mass; its axes are the file's (``axes="file"``,
        the default: an object stands in a scene as it stands in its file, "upright" meaning the
        file's z up) or the principal axes of inertia (``axes="principal"``: x along the axis of
        the smallest moment, z along the largest's, right-handed). ``MeshGeometry.file_pose`` keeps the
        body frame's pose in the file's frame.

        Mass: ``mass`` (kg), or ``density`` (kg/m^3) times the mesh volume. Inertia from the
        mesh (trimesh's exact polyhedral integrals), the full tensor in the body axes. A mesh
        that is not watertight has no defined volume: a warning names it and its convex hull
        gives volume and inertia instead.

        Collision: MuJoCo collides meshes as convex hulls; one hull of the visual mesh by
        default, or with ``decompose=True`` several convex pieces from CoACD (``pip install
        coacd``), so that concave shapes (bowls, mugs) are not filled in; ``concavity`` is CoACD's
        threshold (the largest concavity a piece may keep, relative to the mesh's size): lower
        gives more, tighter pieces (:data:`DEFAULT_CONCAVITY`).
        """
        import trimesh

        path = Path(path)
        label = name or path.stem
        if axes not in MESH_AXES:
            fail("axes", f"one of {MESH_AXES} for {label!r}", repr(axes))
        mesh = _load_mesh(path, label, scale)
        solid = mesh.copy()
        if not mesh.is_watertight:
            warnings.warn(f"mesh {label!r} ({path.name}) is not watertight: using its convex hull for "
                          "volume, mass and inertia", stacklevel=2)
            solid = mesh.convex_hull
        if solid.volume <= 1e-12:
            fail("path", f"a mesh of non-zero volume for {label!r}", f"{str(path)!r} with volume {solid.volume:.3g}")
        if mass is None:
            mass = positive_number("density", density) * float(solid.volume)
        file_pose = np.eye(4)
        if axes == "principal":
            _, principal = trimesh.inertia.principal_axis(solid.moment_inertia)
            file_pose[:3, :3] = principal.T                 # trimesh gives the axes as rows
            if np.linalg.det(file_pose[:3, :3]) < 0:
                file_pose[:3, 2] *= -1
        file_pose[:3, 3] = solid.center_mass
        to_body = np.linalg.inv(file_pose)
        mesh.apply_transform(to_body)                      # the mesh and the solid are separate copies
        solid.apply_transform(to_body)
        hulls = (_convex_pieces(mesh, label, positive_number("concavity", concavity)) if decompose
                 else (np.asarray(mesh.convex_hull.vertices, float),))
        inertia = np.asarray(solid.moment_inertia, float) * (float(mass) / float(solid.mass))
        geometry = MeshGeometry(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32),
                                tuple(hulls), 0.5 * (inertia + inertia.T), float(solid.volume), file_pose)
        half = np.maximum(np.abs(mesh.bounds).max(axis=0), 1e-6)
        return cls(name=label, shape="mesh", size=tuple(half), mass=mass, mesh=geometry, **kw)

    # ---- derived geometry ---------------------------------------------------------------
    def with_name(self, name: str) -> "Object":
        """The same object under another name."""
        return replace(self, name=name)

    @property
    def volume(self) -> float:
        """Volume in m^3."""
        return self.mesh.volume if self.shape == "mesh" else _volume(self.shape, self.size)

    def half_extents(self) -> np.ndarray:
        """(3,) half extents of the body-frame bounding box, metres."""
        s = self.size
        if self.shape in ("box", "ellipsoid", "mesh"):
            return np.asarray(s, float)
        if self.shape == "sphere":
            return np.full(3, s[0])
        if self.shape == "cylinder":
            return np.array([s[0], s[0], s[1]])
        return np.array([s[0], s[0], s[1] + s[0]])          # capsule


def _load_mesh(path: Path, label: str, scale: float):
    """The mesh of ``path`` scaled to metres, checked (readable, triangles, finite vertices, size,
    volume) and turned outwards; a ValueError names ``path`` or ``scale`` otherwise.

    The file is read unprocessed so that non-finite vertices are refused (trimesh's processing
    would drop them and their triangles, leaving a smaller mesh and a wrong mass), then processed
    (duplicate vertices merged) as trimesh does by default."""
    import trimesh

    if not path.is_file():
        fail("path", f"an existing mesh file for {label!r}", f"{str(path)!r} (no such file)")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        fail("path", f"a mesh file trimesh can read for {label!r}", f"{str(path)!r}: {type(e).__name__}: {e}")
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        fail("path", f"a mesh with triangles for {label!r}", f"{str(path)!r} with no faces")
    broken = np.flatnonzero(~np.all(np.isfinite(loaded.vertices), axis=1))
    if len(broken):
        fail("path", f"a mesh with finite vertex coordinates for {label!r}",
             f"{str(path)!r} with {len(broken)} vertices of NaN or inf (first: vertex {int(broken[0])})")
    mesh = loaded.copy().process()
    mesh.apply_scale(positive_number("scale", scale))
    check_extent("scale", float(np.max(mesh.extents)), f"a scale that makes {label!r}",
                 "is the file in millimetres? use scale=0.001", f"scale={scale} making it ")
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    thinnest = float(np.linalg.svd(centred, compute_uv=False)[-1]) / np.sqrt(len(centred))
    if thinnest < 1e-6:
        fail("path", f"a mesh of non-zero volume for {label!r}",
             f"{str(path)!r} whose vertices lie in a plane or on a line")
    if mesh.is_watertight and mesh.volume < 0:     # inward-facing triangles: turn them out
        mesh.invert()
    return mesh


def _convex_pieces(mesh, label: str, concavity: float) -> list[np.ndarray]:
    """Convex decomposition with CoACD (optional dependency) at the concavity threshold ``concavity``,
    at most :data:`MAX_CONVEX_PIECES` pieces, cached on disk.

    A watertight mesh is decomposed as it is: CoACD's preprocessing (for non-manifold input)
    remeshes it on a 50-cell grid first, which thickens thin walls: ACRONYM's mug (87.3 cm^3) came
    out as pieces of 137.7 cm^3 with it, 105.8 cm^3 without (and in 21 s instead of 226 s). A
    scanned mesh takes CoACD 5 to 35 s (16,384 triangles), so the pieces are kept under
    ``<cache_dir>/coacd`` (:func:`mjxgrasp.caches.cache_dir`), keyed by the mesh's vertices
    and faces, the threshold, the cap and CoACD's version: a scene of the same objects is built
    again without decomposing.
    """
    try:
        import coacd
    except ImportError as e:
        raise ImportError(f"decompose=True for {label!r} needs CoACD: pip install coacd") from e
    import hashlib
    import os
    from importlib.metadata import version

    from ..caches import cache_dir

    vertices, faces = np.ascontiguousarray(mesh.vertices, np.float64), np.ascontiguousarray(mesh.faces, np.int64)
    key = hashlib.sha256(vertices.tobytes() + faces.tobytes()
                         + f"{concavity:.6g}/{MAX_CONVEX_PIECES}/{version('coacd')}".encode()).hexdigest()[:32]
    path = cache_dir() / "coacd" / f"{key}.npz"
    if path.is_file():
        with np.load(path) as cached:
            return [cached[f"piece{i}"] for i in range(len(cached.files))]
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), threshold=concavity, max_convex_hull=MAX_CONVEX_PIECES,
                            preprocess_mode="off" if mesh.is_watertight else "auto")
    pieces = [np.asarray(v, float) for v, _ in parts]
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(partial, **{f"piece{i}": v for i, v in enumerate(pieces)})
    os.replace(partial, path)
    return pieces
