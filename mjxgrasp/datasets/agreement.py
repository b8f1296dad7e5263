"""How far mjxgrasp's labels agree with a peer dataset's, and where they differ.

:func:`agreement` compares two label sets of the same grasps: agreement, precision and recall
of mjxgrasp's "held" against the peer's success, each with a 95% Wilson score interval
(:func:`wilson`). :func:`pad_spans` measures each jaw grasp's geometry along its closing line
(from the pads' open positions, the material the pads would meet and how far the line passes
from the object's centre of mass), so that :func:`disagreement_table` can break the
disagreements down by grasp kind: **pinch** (the pads meet a wall, rim or handle thinner than
:data:`PINCH_WIDTH`), **span** (they close across the body, broken down further by the line's
offset from the centre of mass) and **miss** (the pads meet nothing between them).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..grasps import GraspSet
from ..report import table

__all__ = ["Agreement", "OFFSET_BINS", "PINCH_WIDTH", "PadSpans", "agreement", "disagreement_table", "grasp_kinds",
           "pad_spans", "referee_line", "wilson"]

#: Metres: material between the pads thinner than this is a pinch (wall, rim, handle), else a span.
PINCH_WIDTH = 0.02
#: Metres: bins of a span's closing-line offset from the centre of mass (the last one open).
OFFSET_BINS = (0.0, 0.003, 0.006, 0.009, 0.012, 0.02)
KINDS = ("pinch", "span", "miss")


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a proportion ``successes / n`` (NaN, NaN for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, float(centre - half)), min(1.0, float(centre + half))


class Agreement(NamedTuple):
    """Two label sets of n grasps compared; each rate with its 95% Wilson interval."""

    n: int
    agreement: float
    agreement_ci: tuple
    precision: float            #: of mjxgrasp's held, the fraction the peer calls a success
    precision_ci: tuple
    recall: float               #: of the peer's successes, the fraction mjxgrasp holds
    recall_ci: tuple

    def line(self) -> str:
        def cell(name, value, ci):
            return f"{name} {100 * value:.1f}% [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"
        return (f"{self.n} grasps: " + ", ".join(cell(*c) for c in (
            ("agreement", self.agreement, self.agreement_ci), ("precision", self.precision, self.precision_ci),
            ("recall", self.recall, self.recall_ci))) + " (95% Wilson intervals)")


def agreement(held: np.ndarray, success: np.ndarray) -> Agreement:
    """Compare mjxgrasp's ``held`` (N,) bool with a peer's ``success`` (N,) bool."""
    held, success = np.asarray(held, bool), np.asarray(success, bool)
    same, tp = int(np.sum(held == success)), int(np.sum(held & success))
    n_held, n_success = int(held.sum()), int(success.sum())
    return Agreement(len(held), same / max(len(held), 1), wilson(same, len(held)),
                     tp / max(n_held, 1), wilson(tp, n_held), tp / max(n_success, 1), wilson(tp, n_success))


class PadSpans(NamedTuple):
    """Per grasp: ``width`` (N,) m of material between the pads along the closing line (NaN: none),
    ``offset`` (N,) m from the closing line to the object's centre of mass."""

    width: np.ndarray
    offset: np.ndarray


def pad_spans(mesh_vertices: np.ndarray, mesh_faces: np.ndarray, body_pose: np.ndarray, grasps: GraspSet,
              opening: float, pad: tuple = (0.0, 0.0)) -> PadSpans:
    """What each jaw grasp's pads would close on (module docstring).

    Args:
      mesh_vertices, mesh_faces: the object's surface in its body frame (origin at the centre of
        mass; :class:`mjxgrasp.world.objects.MeshGeometry`).
      body_pose: (7,) the body's world pose (position, quaternion w, x, y, z).
      grasps: N grasps in the world frame (x closing, y across the jaw, z approach).
      opening: the jaw's full opening (m).
      pad: (length along z, width along y) of a pad (m), centred on the TCP: rays start on a 3 x 3
        grid over each pad's face at the open position (TCP +- opening / 2 along x) and run
        inward; each pad travels as far as its nearest ray, and the material between the pads
        is the opening less both pads' travel. (0, 0): the closing line alone.
    """
    import jax
    import jax.numpy as jnp

    from ..kernels import raycast as kr

    triangles = np.asarray(mesh_vertices, np.float32)[np.asarray(mesh_faces)]
    meshes = kr.MeshGroup(jnp.asarray(triangles[None]), jnp.ones((1, len(triangles)), bool),
                          jnp.asarray(body_pose[None, :3], jnp.float32),
                          kr.quat_to_mat(jnp.asarray(body_pose[None, 3:], jnp.float32)), jnp.zeros(1, jnp.int32))
    rot = grasps.rotation.astype(np.float64)
    x = rot[:, :, 0]
    half = opening / 2.0
    grid = np.array([(a, b) for a in (-0.5, 0.0, 0.5) for b in (-0.5, 0.0, 0.5)]) * [pad[1], pad[0]]   # (9, 2): y, z
    on_pad = grid[:, 0, None, None] * rot[None, :, :, 1] + grid[:, 1, None, None] * rot[None, :, :, 2]  # (9, N, 3)
    origins = np.stack([grasps.position - half * x + on_pad, grasps.position + half * x + on_pad])       # (2, 9, N, 3)
    dirs = np.broadcast_to(np.stack([x, -x])[:, None], origins.shape)
    first = jax.jit(jax.vmap(lambda o, d: kr.cast(o, d[None], {}, meshes)[0][0]))
    t = np.asarray(first(jnp.asarray(origins.reshape(-1, 3), jnp.float32), jnp.asarray(dirs.reshape(-1, 3),
                                                                                        jnp.float32)), np.float64)
    travel = t.reshape(2, 9, -1).min(axis=1)                                                              # (2, N)
    width = np.where(np.all(travel < opening, axis=0), opening - travel.sum(axis=0), np.nan)
    to_com = body_pose[:3] - grasps.position
    along = np.sum(to_com * x, axis=1, keepdims=True)
    return PadSpans(np.maximum(width, 0.0), np.linalg.norm(to_com - along * x, axis=1))


def grasp_kinds(spans: PadSpans) -> np.ndarray:
    """(N,) kind names (:data:`KINDS`): pinch, span or miss."""
    return np.where(np.isnan(spans.width), "miss", np.where(spans.width < PINCH_WIDTH, "pinch", "span"))


def disagreement_table(held: np.ndarray, success: np.ndarray, spans: PadSpans) -> str:
    """Agreement and disagreements per grasp kind, and for spans per closing-line offset bin."""
    held, success = np.asarray(held, bool), np.asarray(success, bool)
    kinds = grasp_kinds(spans)
    groups = [(kind, kinds == kind) for kind in KINDS]
    span = kinds == "span"
    edges = np.asarray(OFFSET_BINS)
    for lo, hi in zip(edges[:-1], np.append(edges[1:-1], np.inf)):
        name = f"span, offset {1000 * lo:.0f}-{1000 * hi:.0f} mm" if np.isfinite(hi) else f"span, offset >{1000 * lo:.0f} mm"
        groups.append((name, span & (spans.offset >= lo) & (spans.offset < hi)))
    rows = []
    for name, mask in groups:
        n = int(mask.sum())
        if n == 0:
            continue
        rows.append([name, n, f"{100 * np.mean(held[mask] == success[mask]):.0f}%",
                     f"{100 * np.mean(success[mask]):.0f}%", f"{100 * np.mean(held[mask]):.0f}%",
                     int(np.sum(held[mask] & ~success[mask])), int(np.sum(~held[mask] & success[mask]))])
    return table(["grasps", "n", "agree", "peer success", "mjxgrasp held", "held, peer fails",
                  "dropped, peer holds"], rows)


def referee_line(held: np.ndarray, success: np.ndarray, coulomb: np.ndarray, friction: float) -> str:
    """Who a third opinion sides with: ``coulomb`` (N,) bool, the grasps whose contacts hold by
    Coulomb friction at ``friction`` (:func:`mjxgrasp.datasets.antipodal.contact_check`), against
    mjxgrasp's ``held`` and the peer's ``success``, overall and on the grasps where they differ."""
    held, success, coulomb = (np.asarray(a, bool) for a in (held, success, coulomb))
    differ = held != success
    ours, theirs = int(np.sum(differ & (coulomb == held))), int(np.sum(differ & (coulomb == success)))
    return (f"Coulomb check of the contacts at friction {friction:g}: holds {int(coulomb.sum())} of {len(coulomb)}; "
            f"agrees with mjxgrasp on {100 * np.mean(coulomb == held):.1f}%, with the peer on "
            f"{100 * np.mean(coulomb == success):.1f}%; of the {int(differ.sum())} grasps they label differently, "
            f"it sides with mjxgrasp on {ours}, with the peer on {theirs}")
