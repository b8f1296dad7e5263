"""ACRONYM grasp files (Eppner, Mousavian and Fox, ISRR 2021; ``github.com/NVlabs/acronym``) in and out.

An ACRONYM file is an HDF5 file per object: its mesh (``object/file``, relative to the dataset's
root, ``object/scale`` to metres, ``object/mass`` kg, ``object/friction``), 2,000 Franka Panda
grasps (``grasps/transforms``: (N, 4, 4) poses of the hand's base in the scaled mesh's frame; x
closing, z approach, as :meth:`mjxgrasp.GraspSet.from_poses` reads them) and their FleX labels
(``grasps/qualities/flex/object_in_gripper``: 1 where the object stayed in the gripper after
closing and shaking, a free-floating object without gravity).

:func:`read_acronym` turns a file into an :class:`AcronymGrasps`: a free-floating scene of the
object (:meth:`mjxgrasp.Object.from_mesh` with the file's scale, mass and friction, its mesh
frame placed at :data:`FLOAT_HEIGHT` above the scene's unused table), the grasps in that world,
the labels. :func:`write_acronym` writes grasps with mjxgrasp's labels in the same layout (the
hand poses back in the mesh's frame), so that a relabelled file reads back through
:func:`read_acronym` (``quality="mjxgrasp"``) and through ACRONYM's own tools.

Needs ``h5py`` (``pip install mjxgrasp[datasets]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import fail
from ..files import atomic_path, check_output_path
from ..grasps import GraspSet
from ..grippers import ParallelJaw
from ..outcomes import HELD, Outcomes
from ..world.objects import Object
from ..world.scene import Scene

__all__ = ["AcronymGrasps", "FLOAT_HEIGHT", "QUALITIES", "read_acronym", "write_acronym", "write_grasp_file"]

#: Metres between the scene's table and the lowest point of the free-floating object.
FLOAT_HEIGHT = 0.3
#: Label sets a file may hold: FleX's (ACRONYM's own) and mjxgrasp's (:func:`write_acronym`).
QUALITIES = ("flex", "mjxgrasp")


@dataclass(frozen=True)
class AcronymGrasps:
    """One ACRONYM file read into mjxgrasp.

    Attributes:
      path: the HDF5 file.
      mesh_path: the object's mesh file.
      scene: the object alone on a table it never touches (free-floating trials,
        ``TrialConfig(free_floating=True)``, take the table out of the simulation).
      grasps: (N) the file's grasps in the scene's world frame: the hand poses with ``gripper``'s
        flange there (``tcp_offset = gripper.flange_to_tcp``).
      gripper: the jaw the grasps are placed for (:meth:`mjxgrasp.ParallelJaw.franka` or
        :meth:`~mjxgrasp.ParallelJaw.franka_acronym`).
      success: (N,) bool labels of ``quality`` (1 = object in gripper).
      quality: which labels: "flex" or "mjxgrasp".
      mesh_pose: (4, 4) pose of the scaled mesh's frame (the grasps' frame) in the world.
      scale, mass, friction: the file's object settings (mesh units to metres, kg, sliding friction).
    """

    path: Path
    mesh_path: Path
    scene: Scene
    grasps: GraspSet
    success: np.ndarray
    quality: str
    mesh_pose: np.ndarray
    scale: float
    mass: float
    friction: float
    gripper: ParallelJaw

    def hand_poses(self, grasps: GraspSet | None = None) -> np.ndarray:
        """(N, 4, 4) hand-base poses of ``grasps`` (world frame; default this file's) in the mesh's
        frame, as ACRONYM stores them."""
        grasps = self.grasps if grasps is None else grasps
        return np.linalg.inv(self.mesh_pose) @ grasps.to_poses(tcp_offset=self.gripper.flange_to_tcp)


def _h5py():
    try:
        import h5py
    except ImportError as e:
        raise ImportError("reading ACRONYM files needs h5py: pip install h5py (or mjxgrasp[datasets])") from e
    return h5py


def _read(f, key: str, path: Path):
    if key not in f:
        fail("path", f"an ACRONYM grasp file with {key!r}", f"{str(path)!r} without it")
    value = f[key][()]
    return value.decode("utf-8") if isinstance(value, bytes) else value


def read_acronym(path, mesh_root=None, *, quality: str = "flex", decompose: bool = True,
                 gripper: ParallelJaw | None = None) -> AcronymGrasps:
    """Read an ACRONYM grasp file (module docstring).

    Args:
      path: the ``.h5`` file.
      mesh_root: the folder ``object/file`` is relative to; default the file's folder's parent
        (the dataset's layout: ``grasps/<file>.h5`` beside ``meshes/<category>/<id>.obj``).
      quality: the labels to read, "flex" (ACRONYM's) or "mjxgrasp" (a file written by
        :func:`write_acronym`).
      decompose: collide the mesh as CoACD's convex pieces (``Object.from_mesh``, needs
        ``coacd``; the default, since ACRONYM's ShapeNet objects are mostly concave: on 100
        grasps of its table example, one convex hull gave 20% agreement with FleX, the pieces
        82%); False: one convex hull.
      gripper: the jaw to place the hand poses for; default :meth:`mjxgrasp.ParallelJaw.franka`.
    """
    h5py = _h5py()
    gripper = ParallelJaw.franka() if gripper is None else gripper
    if not isinstance(gripper, ParallelJaw):
        fail("gripper", "None or an mjxgrasp.ParallelJaw (ACRONYM's grasps are Franka Hand grasps)",
             type(gripper).__name__)
    path = Path(path)
    if not path.is_file():
        fail("path", "an ACRONYM grasp file (.h5)", repr(str(path)))
    if quality not in QUALITIES:
        fail("quality", f"one of {QUALITIES}", repr(quality))
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        fail("path", "a readable HDF5 file", f"{str(path)!r}: {e}")
    with f:
        mesh_file = _read(f, "object/file", path)
        scale, mass, friction = (float(_read(f, f"object/{k}", path)) for k in ("scale", "mass", "friction"))
        hands = np.asarray(_read(f, "grasps/transforms", path), np.float64)
        success = np.asarray(_read(f, f"grasps/qualities/{quality}/object_in_gripper", path)).reshape(-1) > 0
    root = path.parent.parent if mesh_root is None else Path(mesh_root)
    mesh_path = root / mesh_file
    if not mesh_path.is_file():
        fail("mesh_root", f"the folder of the file's mesh {mesh_file!r}", f"{str(root)!r} without it")
    obj = Object.from_mesh(mesh_path, name=Path(mesh_file).stem[:12], scale=scale, mass=mass, friction=friction,
                           decompose=decompose)
    lowest = float(np.min(obj.mesh.vertices[:, 2]))          # body frame = file axes, origin at the centre of mass
    body = np.array([0.0, 0.0, FLOAT_HEIGHT - lowest, 1.0, 0.0, 0.0, 0.0])
    scene = Scene((obj,), "table", body[None])
    mesh_pose = np.eye(4)
    mesh_pose[:3, 3] = body[:3]
    mesh_pose = mesh_pose @ np.linalg.inv(obj.mesh.file_pose)
    grasps = GraspSet.from_poses(mesh_pose @ hands, tcp_offset=gripper.flange_to_tcp)
    return AcronymGrasps(path, mesh_path, scene, grasps, success, quality, mesh_pose, scale, mass, friction, gripper)


def write_acronym(path, source: AcronymGrasps, grasps: GraspSet, outcomes: Outcomes) -> None:
    """Write ``grasps`` (world frame of ``source.scene``) and their ``outcomes`` as an ACRONYM file.

    The object is ``source``'s (its mesh file, scale, mass, friction); the grasps are stored as
    hand poses in the mesh's frame (``grasps/transforms``), their labels as
    ``grasps/qualities/mjxgrasp/object_in_gripper`` (1 = held) with ``label`` and ``reason``
    codes (:data:`mjxgrasp.outcomes.LABELS`, ``REASONS``) beside it and the engine as an
    attribute; ``source``'s FleX labels are kept where the grasps are ``source``'s own (same
    count and TCPs within 1e-6 m). Written through a temporary file (:mod:`mjxgrasp.files`).
    """
    path = check_output_path("path", path)
    if not isinstance(source, AcronymGrasps):
        fail("source", "an AcronymGrasps (read_acronym)", type(source).__name__)
    if not isinstance(grasps, GraspSet) or not isinstance(outcomes, Outcomes) or len(grasps) != len(outcomes):
        fail("outcomes", f"Outcomes of the {len(grasps)} grasps", f"{len(outcomes)} rows")
    hands = source.hand_poses(grasps)
    own = len(grasps) == len(source.grasps) and np.allclose(grasps.position, source.grasps.position, atol=1e-6)
    root = source.path.parent.parent
    mesh_file = source.mesh_path.relative_to(root) if source.mesh_path.is_relative_to(root) else source.mesh_path
    write_grasp_file(path, mesh_file, source.scale, source.mass, source.friction, hands, outcomes,
                     flex=source.success if own and source.quality == "flex" else None)


def write_grasp_file(path, mesh_file, scale: float, mass: float, friction: float, hands: np.ndarray,
                     outcomes: Outcomes, *, gripper: str = "panda", flex: np.ndarray | None = None) -> None:
    """Write one ACRONYM grasp file: the object's ``mesh_file`` (relative to the dataset's root),
    ``scale``, ``mass`` (kg), ``friction``; ``hands`` (N, 4, 4) hand-base poses in the scaled mesh's
    frame; mjxgrasp's labels from ``outcomes`` (module docstring) and, given, FleX's ``flex``
    (N,) bool. Through a temporary file (:mod:`mjxgrasp.files`)."""
    h5py = _h5py()
    path = check_output_path("path", path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f["object/file"] = str(mesh_file)
        f["object/scale"], f["object/mass"], f["object/friction"] = float(scale), float(mass), float(friction)
        f["gripper/type"] = gripper
        f["grasps/transforms"] = np.asarray(hands, np.float64)
        if flex is not None:
            f["grasps/qualities/flex/object_in_gripper"] = np.asarray(flex).astype(np.int64)
        labels = f.create_group("grasps/qualities/mjxgrasp")
        labels["object_in_gripper"] = (outcomes.label == HELD).astype(np.int64)
        labels["label"], labels["reason"] = outcomes.label, outcomes.reason
        labels.attrs["engine"] = outcomes.engine or ""
