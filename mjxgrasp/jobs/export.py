"""Exporting a labelled dataset's jaw grasps in ACRONYM's layout, so that models built on ACRONYM read our labels.

:func:`export_acronym` writes, per object (rows grouped by ``object_hash``), ``grasps/<name>_<hash>.h5``
(:func:`mjxgrasp.datasets.acronym.write_grasp_file`: the hand-base poses in the object's body frame,
mjxgrasp's labels, mass and friction, scale 1) and the object's surface in that frame as
``meshes/<hash>.obj``: the folder is an ACRONYM root, readable by
:func:`mjxgrasp.datasets.acronym.read_acronym` (``quality="mjxgrasp"``) and ACRONYM's own tools.
The hand poses place the jaw's flange (:attr:`mjxgrasp.ParallelJaw.flange_to_tcp` behind the
TCP); ``gripper/type`` is "panda" for the Franka preset, the preset's name otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import fail
from ..files import atomic_path
from ..rotations import pose_matrix

__all__ = ["export_acronym"]


def export_acronym(dataset, out_dir) -> list[Path]:
    """Write the jaw rows of ``dataset`` (:class:`~mjxgrasp.jobs.dataset.Dataset`) as an ACRONYM root
    at ``out_dir`` (module docstring); returns the grasp files written."""
    from ..candidates.uniform import object_surfaces
    from ..datasets.acronym import write_grasp_file

    out_dir = Path(out_dir)
    table = dataset.table()
    kind, obj_hash, obj_index, unit = (table.column(c).to_numpy(zero_copy_only=False)
                                       for c in ("gripper_kind", "object_hash", "object", "unit"))
    jaw = np.flatnonzero((kind == "jaw") & (obj_index >= 0))
    if len(jaw) == 0:
        fail("dataset", "a dataset with jaw grasps on objects (ACRONYM holds parallel-jaw grasps)",
             f"{str(dataset.path)!r} without any")
    (out_dir / "grasps").mkdir(parents=True, exist_ok=True)
    (out_dir / "meshes").mkdir(exist_ok=True)
    written = []
    for h in sorted(set(obj_hash[jaw])):
        rows = jaw[obj_hash[jaw] == h]
        hands = np.empty((len(rows), 4, 4))
        for u, i in sorted(set(zip(unit[rows].tolist(), obj_index[rows].tolist()))):   # one scene pose each
            mine = (unit[rows] == u) & (obj_index[rows] == i)
            row = int(rows[mine][0])
            flange = dataset.unit(row).gripper.build().flange_to_tcp
            body = pose_matrix(dataset.scene(row).poses[i])
            hands[mine] = np.linalg.inv(body) @ dataset.grasps(rows[mine]).to_poses(tcp_offset=flange)
        scene, i = dataset.scene(int(rows[0])), int(obj_index[rows[0]])
        obj, body = scene.objects[i], pose_matrix(scene.poses[i])
        mesh = object_surfaces(scene)[i].apply_transform(np.linalg.inv(body))
        mesh_file = Path("meshes") / f"{h}.obj"
        with atomic_path(out_dir / mesh_file) as tmp:
            mesh.export(tmp, file_type="obj")
        preset = dataset.unit(int(rows[0])).gripper.preset
        path = out_dir / "grasps" / f"{obj.name}_{h}.h5"
        write_grasp_file(path, mesh_file, 1.0, obj.mass, obj.friction, hands, dataset.outcomes(rows),
                         gripper="panda" if preset == "franka" else preset)
        written.append(path)
    return written
