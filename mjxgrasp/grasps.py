"""Grasp sets: padded batches of tool poses with scores."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._checks import bool_array, fail, float_array
from .files import write_json
from .io import read_json

__all__ = ["GraspSet", "frames_from_approach"]


def frames_from_approach(approach: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Right-handed gripper frames whose z column is ``approach``.

    x is ``reference`` (default: the frame's x axis) projected onto the plane orthogonal
    to z; where that is degenerate (approach within ~8 degrees of ``reference``) the
    frame's y axis is projected instead. y = z x x. This is the "arbitrary but fixed"
    closing direction of a suction cup: deterministic for a given approach.

    Args:
      approach: (N, 3) direction vectors (normalised here); every row finite and non-zero,
        else a ValueError names ``approach`` and the rows (a zero vector has no frame).
      reference: (3,) preferred x direction, finite and non-zero (normalised here).

    Returns:
      (N, 3, 3) float32 rotations, columns (x, y, z).
    """
    approach = _numbers("approach", approach, (3,), "direction vectors")
    if approach.ndim != 2 or approach.shape[1] != 3:
        fail("approach", "an (N, 3) array of direction vectors", f"shape {approach.shape}")
    z = approach / _nonzero_norms("approach", approach)[:, None]
    ref = np.array([1.0, 0.0, 0.0]) if reference is None else float_array("reference", reference, (3,), np.float64)
    if not np.linalg.norm(ref) > 1e-9:
        fail("reference", "a non-zero (3,) direction", ref.tolist())
    ref = ref / np.linalg.norm(ref)
    alt = np.array([0.0, 1.0, 0.0]) if abs(ref[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    use = np.where(np.abs(z @ ref)[:, None] > 0.99, alt, ref)
    x = use - np.sum(use * z, axis=-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1).astype(np.float32)


def _nonzero_norms(name: str, vectors: np.ndarray) -> np.ndarray:
    """(N,) float64 norms of (N, 3) ``vectors``, or a ValueError naming ``name`` and the rows
    that are zero or not finite."""
    norm = np.linalg.norm(vectors.astype(np.float64), axis=-1)
    bad = np.flatnonzero(~(np.isfinite(norm) & (norm > 1e-9)))
    if len(bad):
        listed = ", ".join(str(int(i)) for i in bad[:10]) + (f" and {len(bad) - 10} more" if len(bad) > 10 else "")
        fail(name, "finite non-zero vectors (a zero vector has no direction)",
             f"zero or non-finite vectors in rows {listed}")
    return norm


def _short(value, limit: int = 80) -> str:
    """``repr`` of ``value`` (an array as its list), cut to ``limit`` characters."""
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _bad_row(value, row_shape: tuple):
    """``(i, row)``: the first row of ``value`` that is not an array of real numbers of
    ``row_shape``; None if every row is (or ``value`` has no rows)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        return None
    for i, row in enumerate(value):
        try:
            r = np.asarray(row)
        except ValueError:                                  # rows within the row of different lengths
            return i, row
        if r.dtype.kind not in "fiu" or r.shape != row_shape:
            return i, row
    return None


def _numbers(name: str, value, row_shape: tuple, what: str) -> np.ndarray:
    """``value`` as an array of real numbers (shape unchecked), or a ValueError naming ``name``
    and the first row (of ``row_shape``) that holds something else: a string, None (a NaN written
    to JSON as null), a bool, rows of different lengths."""
    try:
        arr = np.asarray(value)
    except ValueError:                                      # rows of different lengths
        arr = None
    if arr is not None and arr.dtype.kind in "fiu":
        return arr
    bad = _bad_row(value, row_shape)
    got = _short(value) if bad is None else f"row {bad[0]}: {_short(bad[1])}"
    fail(name, f"real numbers ({what})", got)


def _tcp_vector(tcp_offset) -> np.ndarray:
    """(3,) float64 tool centre point in the pose frame: a distance along +z, or a vector."""
    off = np.asarray(tcp_offset)
    if off.ndim == 0:
        off = np.array([0.0, 0.0, off])
    elif off.shape != (3,):
        fail("tcp_offset", "a number (metres along the pose's +z) or a (3,) vector in the pose frame",
             f"shape {off.shape}")
    return float_array("tcp_offset", off, (3,), np.float64)


def _check_worst(err: np.ndarray, tol: float, expected: str, name: str = "poses", row: str = "pose") -> None:
    """Fail on ``name`` if any per-row error exceeds ``tol``, naming the worst row."""
    if err.size and err.max() > tol:
        i = int(err.argmax())
        fail(name, f"{expected} (within {tol:g})", f"{row} {i} off by {err[i]:.3g}")


def _rotation_error(rot: np.ndarray) -> np.ndarray:
    """(N,) largest deviation of (N, 3, 3) matrices from orthonormal with det +1."""
    rot = rot.astype(np.float64)
    orth = np.abs(np.swapaxes(rot, -1, -2) @ rot - np.eye(3)).max(axis=(-2, -1), initial=0.0)
    return np.maximum(orth, np.abs(np.linalg.det(rot) - 1.0))


#: Tolerance of the rotation and approach checks of :class:`GraspSet` (float32 frames).
FRAME_TOL = 1e-3
#: Per field of :class:`GraspSet`: the shape of one row and what its numbers are.
_ROWS = {"position": ((3,), "metres"), "approach": ((3,), "unit vectors"),
         "rotation": ((3, 3), "rotation matrices"), "score": ((), "scores"), "uv": ((2,), "pixels")}
#: The keys every record of :meth:`GraspSet.from_records` needs.
_RECORD_KEYS = ("position", "approach", "rotation")


@dataclass(frozen=True)
class GraspSet:
    """N grasp candidates (possibly padded), best first among the valid ones.

    All vectors are in ``frame`` ("world" when the camera has a pose, else "camera").

    Hand-made grasps need only ``position`` and one of ``rotation`` / ``approach``:
    ``GraspSet(position=p, rotation=r)`` takes the approach from the rotation's z column,
    ``GraspSet(position=p, approach=a)`` the frames of :func:`frames_from_approach`; the score
    defaults to 0, ``uv`` to NaN (no pixel) and every row is valid. Every field must hold real
    numbers: anything else (strings, None) is a ValueError naming the field and the first row
    that holds it.

    Attributes:
      position: (N, 3) metres, tool centre point: for suction the cup centre's contact
        point on the surface, for a jaw the point midway between the pad centres.
      approach: (N, 3) unit vectors from the gripper into the surface.
      rotation: (N, 3, 3) gripper frames, columns x = closing direction (jaw axis;
        arbitrary but fixed for suction), y = z x x, z = approach: on valid rows
        orthonormal with det +1 and z equal to ``approach``, within ``FRAME_TOL`` (1e-3).
      score: (N,) ranking score (higher is better; -inf on padding).
      uv: (N, 2) pixel (column, row) the grasp came from, or NaN where it has none.
      valid: (N,) bool, False on padding rows.
      frame: "world" or "camera".
    """

    position: np.ndarray
    approach: np.ndarray | None = None
    rotation: np.ndarray | None = None
    score: np.ndarray | None = None
    uv: np.ndarray | None = None
    valid: np.ndarray | None = None
    frame: str = "world"

    def __post_init__(self):
        pos = _numbers("position", self.position, *_ROWS["position"])
        if pos.ndim != 2 or pos.shape[1] != 3:
            fail("position", "an (N, 3) array of metres", f"shape {pos.shape}")
        n = pos.shape[0]
        for name, default in (("score", np.zeros(n)), ("uv", np.full((n, 2), np.nan)), ("valid", np.ones(n, bool))):
            if getattr(self, name) is None:
                object.__setattr__(self, name, default)
        for name in ("approach", "rotation", "score", "uv"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _numbers(name, getattr(self, name), *_ROWS[name]))
        valid = bool_array("valid", self.valid, (n,))
        if self.rotation is None and self.approach is None:
            fail("rotation", "(N, 3, 3) gripper frames, or an approach (N, 3) to derive them from", "neither")
        if self.rotation is None:
            approach = float_array("approach", self.approach, (n, 3), np.float64)
            norm = np.linalg.norm(approach, axis=1)
            zero = np.flatnonzero(valid & (norm < 1e-9))
            if len(zero):
                fail("approach", "non-zero vectors on valid rows", f"a zero vector in row {int(zero[0])}")
            approach = np.where(norm[:, None] < 1e-9, [0.0, 0.0, 1.0], approach / np.maximum(norm, 1e-9)[:, None])
            object.__setattr__(self, "approach", approach)
            object.__setattr__(self, "rotation", frames_from_approach(approach))
        elif self.approach is None:
            rotation = float_array("rotation", self.rotation, (n, 3, 3), np.float64)
            object.__setattr__(self, "approach", rotation[:, :, 2])
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "position", float_array("position", np.where(valid[:, None], pos, 0), (n, 3)))
        object.__setattr__(self, "approach", float_array(
            "approach", np.where(valid[:, None], self.approach, 0), (n, 3)))
        object.__setattr__(self, "rotation", float_array(
            "rotation", np.where(valid[:, None, None], self.rotation, 0), (n, 3, 3)))
        _check_worst(np.where(valid, _rotation_error(self.rotation), 0.0), FRAME_TOL,
                     "frames orthonormal with det +1 on valid rows", "rotation", "row")
        _check_worst(np.where(valid, np.abs(self.approach - self.rotation[:, :, 2]).max(axis=-1, initial=0.0), 0.0),
                     FRAME_TOL, "the z column of rotation on valid rows", "approach", "row")
        score = np.asarray(self.score, np.float32)
        if score.shape != (n,) or np.any(np.isnan(score)):
            fail("score", f"({n},) numbers without NaN", f"shape {score.shape}")
        object.__setattr__(self, "score", score)
        uv = np.asarray(self.uv, np.float32)
        if uv.shape != (n, 2):
            fail("uv", f"shape ({n}, 2)", f"shape {uv.shape}")
        object.__setattr__(self, "uv", uv)
        if self.frame not in ("world", "camera"):
            fail("frame", '"world" or "camera"', repr(self.frame))

    @classmethod
    def from_poses(cls, poses, *, tcp_offset=0.0, score=None, frame: str = "world") -> GraspSet:
        """Grasps from gripper base (flange) poses, e.g. those of simulated grasp datasets.

        Convention: the pose's rotation block has the columns of :attr:`rotation`, i.e.
        x = closing direction, y = z x x, z = approach (pointing from the gripper into the
        object), so ``approach`` is the pose's z column. The tool centre point is at
        ``tcp_offset`` in the pose frame: position = p + R @ tcp_offset.

        Args:
          poses: (N, 4, 4) homogeneous transforms (metres) of the gripper base in ``frame``;
            a single pose must be passed as ``pose[None]``. Rotation blocks must be
            orthonormal with det +1 within 1e-4 and are then snapped to the nearest rotation.
          tcp_offset: the tool centre point in the pose frame: a number d (metres along the
            pose's +z, e.g. about 0.1034 for a Franka hand's flange to finger-pad centre) or
            a (3,) vector (metres).
          score: (N,) ranking scores; default zeros.
          frame: "world" or "camera".

        Returns:
          A GraspSet with all N rows valid and uv NaN.
        """
        poses = _numbers("poses", poses, (4, 4), "4x4 transforms, metres")
        if poses.ndim == 2:
            fail("poses", "an (N, 4, 4) stack (pass a single pose as pose[None])", f"shape {poses.shape}")
        poses = float_array("poses", poses, (None, 4, 4), np.float64)
        _check_worst(np.abs(poses[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=-1), 1e-6,
                     "last row [0, 0, 0, 1]")
        rot = poses[:, :3, :3]
        _check_worst(_rotation_error(rot), 1e-4, "rotation blocks orthonormal with det +1")
        u, _, vt = np.linalg.svd(rot)
        rot = u @ vt
        n = len(poses)
        return cls(position=poses[:, :3, 3] + rot @ _tcp_vector(tcp_offset), approach=rot[:, :, 2],
                   rotation=rot, score=np.zeros(n) if score is None else score,
                   uv=np.full((n, 2), np.nan), valid=np.ones(n, bool), frame=frame)

    def to_poses(self, *, tcp_offset=0.0) -> np.ndarray:
        """Gripper base poses, the inverse of :meth:`from_poses` (same convention and ``tcp_offset``).

        Args:
          tcp_offset: the tool centre point in the pose frame: a number d (metres along +z)
            or a (3,) vector (metres).

        Returns:
          (N, 4, 4) float64 transforms in :attr:`frame`: rotation block = :attr:`rotation`,
          translation = position - rotation @ tcp_offset. Padding rows are all NaN, so they
          cannot be executed by mistake.
        """
        rot = self.rotation.astype(np.float64)
        poses = np.zeros((len(self), 4, 4))
        poses[:, :3, :3] = rot
        poses[:, :3, 3] = self.position - rot @ _tcp_vector(tcp_offset)
        poses[:, 3, 3] = 1.0
        return np.where(self.valid[:, None, None], poses, np.nan)

    def __len__(self) -> int:
        return int(self.position.shape[0])

    @property
    def n_valid(self) -> int:
        """Number of real (non-padding) grasps."""
        return int(self.valid.sum())

    _FIELDS = ("position", "approach", "rotation", "score", "uv", "valid")

    def take(self, rows) -> GraspSet:
        """The grasps of ``rows`` (indices or a bool mask), in that order, padding rows included."""
        return GraspSet(*(getattr(self, f)[rows] for f in self._FIELDS), frame=self.frame)

    def masked(self, keep) -> GraspSet:
        """The same rows, valid only where ``keep`` (N,) bool is True too (the others become padding)."""
        keep = bool_array("keep", keep, (len(self),))
        return GraspSet(self.position, self.approach, self.rotation, self.score, self.uv, self.valid & keep,
                        self.frame)

    @classmethod
    def concatenate(cls, sets) -> GraspSet:
        """The rows of several GraspSets of one frame, one after the other."""
        sets = list(sets)
        if not sets or len({s.frame for s in sets}) != 1:
            fail("sets", "a non-empty sequence of GraspSets of one frame", [s.frame for s in sets])
        return cls(*(np.concatenate([getattr(s, f) for s in sets]) for f in cls._FIELDS), frame=sets[0].frame)

    def compact(self) -> GraspSet:
        """Only the valid rows, in score order (best first)."""
        keep = np.flatnonzero(self.valid)
        keep = keep[np.argsort(-self.score[keep], kind="stable")]
        return GraspSet(self.position[keep], self.approach[keep], self.rotation[keep], self.score[keep],
                        self.uv[keep], self.valid[keep], self.frame)

    def top(self, k: int) -> GraspSet:
        """The ``k`` best valid grasps (fewer if there are fewer)."""
        c = self.compact()
        return GraspSet(c.position[:k], c.approach[:k], c.rotation[:k], c.score[:k], c.uv[:k],
                        c.valid[:k], c.frame)

    def to_records(self) -> list[dict]:
        """The valid grasps, best first, as JSON-ready dicts (metres, unit vectors, pixels)."""
        c = self.compact()
        return [{"rank": i, "score": float(c.score[i]), "position": c.position[i].tolist(),
                 "approach": c.approach[i].tolist(), "rotation": c.rotation[i].tolist(),
                 "uv": c.uv[i].tolist(), "frame": c.frame} for i in range(len(c))]

    @classmethod
    def from_records(cls, records) -> GraspSet:
        """The grasps of :meth:`to_records`' dicts, in record order (all rows valid unless a record says
        otherwise).

        Every record needs ``position`` (metres), ``approach`` and ``rotation``; optional are
        ``score`` (default 0; None, a non-finite score written to JSON, is -inf), ``uv`` (default
        or None entries: NaN), ``valid`` (default True) and ``frame`` (default "world", one for
        all records); other keys (``rank``, labels) are ignored, so labelled records read too.
        Non-numbers are a ValueError naming the field and the row (:class:`GraspSet`).
        """
        if isinstance(records, (str, bytes, dict)) or not isinstance(records, Sequence):
            fail("records", "a list of grasp records (dicts)", _short(records))
        for i, r in enumerate(records):
            missing = [k for k in _RECORD_KEYS if not isinstance(r, dict) or k not in r]
            if missing:
                fail("records", f"dicts with {', '.join(_RECORD_KEYS)}", f"record {i} without {missing}: {_short(r)}")
        frames = {r.get("frame", "world") for r in records}
        if len(frames) > 1:
            fail("records", "records of one frame", sorted(map(repr, frames)))
        frame = frames.pop() if frames else "world"
        if not records:
            return cls(np.zeros((0, 3)), rotation=np.zeros((0, 3, 3)), frame=frame)
        score = [r.get("score", 0.0) for r in records]
        return cls(position=[r["position"] for r in records], approach=[r["approach"] for r in records],
                   rotation=[r["rotation"] for r in records], score=[-np.inf if s is None else s for s in score],
                   uv=[_uv_or_nan(r.get("uv")) for r in records],
                   valid=np.array([r.get("valid", True) for r in records]), frame=frame)

    @classmethod
    def from_json(cls, path) -> GraspSet:
        """:meth:`from_records` of a JSON file written by :meth:`to_json`."""
        return cls.from_records(read_json(path, "path", "grasps JSON file (GraspSet.to_json)"))

    def to_json(self, path) -> None:
        """Write :meth:`to_records` to ``path`` as a JSON list: strict JSON (NaN as null), through a
        temporary file renamed over ``path`` (:func:`mjxgrasp.files.write_json`)."""
        write_json(path, self.to_records())


def _uv_or_nan(uv):
    """A record's ``uv`` with JSON nulls (no pixel) as NaN."""
    if uv is None:
        return [np.nan, np.nan]
    return [np.nan if v is None else v for v in uv] if isinstance(uv, (list, tuple)) else uv
