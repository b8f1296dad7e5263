"""MuJoCo geoms as rerun archetypes (boxes, ellipsoids, cylinders, capsules, meshes)."""

from __future__ import annotations

import numpy as np

from ..rotations import quat_to_matrix


_DEFAULT_GEOM_RGBA = np.array([0.5, 0.5, 0.5, 1.0], np.float32)   # MuJoCo's default: a material's colour shows
PLANE_HALF_SIZE = 1.0    # m: half extent drawn for an infinite MuJoCo plane (size 0)


def _geom_rgba(model, g: int) -> np.ndarray:
    """The colour MuJoCo draws geom ``g`` with: its rgba, or its material's where rgba is the default."""
    rgba = np.asarray(model.geom_rgba[g], np.float32)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.array_equal(rgba, _DEFAULT_GEOM_RGBA):
        rgba = np.asarray(model.mat_rgba[mat], np.float32)
    return rgba


def _xyzw(q_wxyz) -> np.ndarray:
    q = np.asarray(q_wxyz, np.float64).reshape(-1, 4)
    return q[:, [1, 2, 3, 0]].astype(np.float32)


def _mesh_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) of a triangle mesh (rerun shades meshes with them)."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0, normals / np.maximum(length, 1e-30), [0.0, 0.0, 1.0])


def _log_geoms(rr, rec, path: str, model, geoms, static: bool) -> list[str]:
    """Log geoms ``[(geom id, position (3,), rotation quat wxyz (4,))]`` (poses in the entity's
    frame) at ``path``, one batch per archetype; returns the names of the archetypes logged."""
    import mujoco

    T = mujoco.mjtGeom
    solid = rr.components.FillMode.Solid
    batches = {k: {"size": [], "pos": [], "quat": [], "rgba": []}
               for k in ("box", "ellipsoid", "cylinder", "capsule")}
    mesh_v, mesh_f, mesh_n, mesh_c, n_vert = [], [], [], [], 0
    for g, pos, quat in geoms:
        kind, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], np.float64)
        rgba = np.clip(np.round(_geom_rgba(model, g) * 255), 0, 255).astype(np.uint8)
        if kind in (T.mjGEOM_BOX, T.mjGEOM_PLANE):
            half = size.copy() if kind == T.mjGEOM_BOX else np.array(
                [size[0] or PLANE_HALF_SIZE, size[1] or PLANE_HALF_SIZE, 0.0])
            key, size = "box", half
        elif kind in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
            key, size = "ellipsoid", (np.full(3, size[0]) if kind == T.mjGEOM_SPHERE else size)
        elif kind == T.mjGEOM_CYLINDER:
            key, size = "cylinder", size[:2]
        elif kind == T.mjGEOM_CAPSULE:
            key, size = "capsule", size[:2]
            # rerun's capsule starts at its origin and runs along +z: move it back by half its length.
            pos = pos - quat_to_matrix(quat)[:, 2] * size[1]
        elif kind == T.mjGEOM_MESH:
            mid = int(model.geom_dataid[g])
            va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
            fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
            local = np.asarray(model.mesh_vert[va:va + vn], np.float64)
            faces = np.asarray(model.mesh_face[fa:fa + fn], np.int64)
            verts = local @ quat_to_matrix(quat).T + pos
            mesh_v.append(verts)
            mesh_f.append(faces + n_vert)
            mesh_n.append(_mesh_normals(verts, faces))
            mesh_c.append(np.repeat(rgba[None], vn, axis=0))
            n_vert += vn
            continue
        else:
            import warnings

            warnings.warn(f"mjxgrasp.log.log_scene: geom {model.geom(g).name or g!r} of type "
                          f"{T(kind).name} is not drawn (only primitives and meshes are)", stacklevel=3)
            continue
        b = batches[key]
        b["size"].append(size)
        b["pos"].append(pos)
        b["quat"].append(quat)
        b["rgba"].append(rgba)
    logged = []
    for key, b in batches.items():
        if not b["size"]:
            continue
        size = np.array(b["size"], np.float32)
        pose = dict(quaternions=_xyzw(b["quat"]), colors=np.array(b["rgba"]), fill_mode=solid)
        centres = np.array(b["pos"], np.float32)
        if key == "box":
            arch = rr.Boxes3D(half_sizes=size, centers=centres, **pose)
        elif key == "ellipsoid":
            arch = rr.Ellipsoids3D(half_sizes=size, centers=centres, **pose)
        elif key == "cylinder":
            arch = rr.Cylinders3D(radii=size[:, 0], lengths=2 * size[:, 1], centers=centres, **pose)
        else:
            arch = rr.Capsules3D(radii=size[:, 0], lengths=2 * size[:, 1], translations=centres, **pose)
        rec.log(path, arch, static=static)
        logged.append(type(arch).__name__)
    if mesh_v:
        rec.log(path, rr.Mesh3D(vertex_positions=np.concatenate(mesh_v).astype(np.float32),
                                triangle_indices=np.concatenate(mesh_f).astype(np.uint32),
                                vertex_normals=np.concatenate(mesh_n).astype(np.float32),
                                vertex_colors=np.concatenate(mesh_c)), static=static)
        logged.append("Mesh3D")
    return logged
