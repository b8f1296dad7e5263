"""Results of grasp trials: a label per trial, with the physics that decided it."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._checks import fail

__all__ = ["LABELS", "REASONS", "Outcomes", "is_held", "label_from_quantities", "held_time", "still_closing",
           "HELD_RISE_FRACTION", "STILL_CLOSING_FRACTION"]

#: Labels, by code.
LABELS = ("held", "dropped", "invalid")
HELD, DROPPED, INVALID = range(3)

#: Why a trial is invalid, by code (0 for valid trials).
REASONS = ("", "collision at pre-grasp", "no contact", "unsealed", "unstable simulation", "still closing")
NONE, COLLISION, NO_CONTACT, UNSEALED, UNSTABLE, STILL_CLOSING = range(6)

#: A jaw whose opening still shrinks faster than this fraction of its closing speed at the end of
#: the close phase is still closing (``invalid: still closing``): the close phase was too short
#: for its pads to reach the object, or to settle on it.
STILL_CLOSING_FRACTION = 0.1


def still_closing(opening_rate, speed: float):
    """Whether a jaw is still closing at the end of the close phase: its opening's rate of change
    ``opening_rate`` (m/s, any shape; negative while closing) against its closing ``speed`` (m/s)."""
    return opening_rate < -STILL_CLOSING_FRACTION * speed


#: A held object has risen by at least this fraction of the lift height.
HELD_RISE_FRACTION = 0.5


def is_held(touching, risen, lift_height):
    """The held rule of every engine: the gripper still touches the object (both pads, or a
    sealed lip) at the end and the object has risen by ``HELD_RISE_FRACTION`` of the lift."""
    return touching & (risen >= HELD_RISE_FRACTION * lift_height)


def grip_at_end(last_touch, sealed, suction: bool, drop_step, config):
    """The grip rule of every engine at a trial's end (:attr:`~mjxgrasp.trials.protocol.TrialConfig.grip_window`).

    Args:
      last_touch: (..., P) int, the step (``step_end``) at which each of the gripper's P pads
        (jaw: both pads; cup: the lip) last touched the grasped object, -1 for never.
      sealed: (...) bool, the cup still sealed at the end (ignored for a jaw).
      suction: whether the gripper is a cup.
      drop_step: (...) int, the step a jaw lost the object (< 0 for none; a cup: the break).
      config: the trial.

    Returns:
      ``(grip, drop_step)``: every pad touched within the window (and a cup still sealed);
      a jaw's drop within the window is none (-1).
    """
    recent = np.all(np.asarray(last_touch) > config.n_steps - config.grip_window_steps, axis=-1)
    grip = recent & (np.asarray(sealed) if suction else True)
    return grip, (np.asarray(drop_step) if suction else np.where(grip, -1, drop_step))


def label_from_quantities(reason, grip, risen, lift_height):
    """The label rule of every engine: invalid where there is a reason, else held iff the
    gripper holds the object at the end (both pads touch it, or the lip is sealed on it and
    touches it, within :attr:`~mjxgrasp.trials.protocol.TrialConfig.grip_window`) and
    it rose by ``HELD_RISE_FRACTION`` of the lift (:func:`is_held`), else dropped."""
    held = is_held(grip, risen, lift_height)
    return np.where(reason != NONE, INVALID, np.where(held, HELD, DROPPED)).astype(np.int8)


def held_time(drop_step, kept, config):
    """Seconds from the start of the lift until the drop, the time-held rule of every engine.

    ``drop_step``: the step at which the object left the gripper after the close phase, < 0
    for none; ``kept``: where there was no drop, whether the gripper still had the object (a
    jaw always; a cup while sealed or touching). No drop and kept: the whole lift, shake and
    hold; no drop and not kept (a seal lost before the lift): 0. Never negative.
    """
    lift_start = config.boundaries()[3]
    full = config.n_steps * config.timestep - lift_start
    dropped = np.asarray(drop_step) * config.timestep - lift_start
    return np.maximum(np.where(np.asarray(drop_step) < 0, np.where(kept, full, 0.0), dropped), 0.0)


@dataclass(frozen=True)
class Outcomes:
    """N trial results.

    Attributes:
      label: (N,) int8 code into ``LABELS``: held / dropped / invalid.
      reason: (N,) int8 code into ``REASONS``, 0 unless invalid.
      time_held: (N,) seconds from the start of the lift until the object left the gripper
        (the whole lift, shake and hold if it never did).
      slip: (N,) metres the object moved in the gripper (TCP) frame from the end of the
        close phase to the end of the trial (or to the drop).
      peak_force: (N,) newtons, largest total normal force between gripper and object.
      final_pose: (N, 7) object position (m) and quaternion (w, x, y, z) at the end: of
        ``object``, or where that is -1 of the grasp's ``object_index`` (object 0 by default).
      object: (N,) int16 index into the scene's objects of the trial's object: the
        ``object_index`` the trials were run for, else the object the cup's lip touched or
        the jaw's pads held at the end of the close; -1 where there is none (a collision at
        the pre-grasp pose, nothing touched, padding rows).
      robustness: (N,) fraction of the trial's perturbed copies that were held
        (:class:`mjxgrasp.Perturbation`; NaN on padding rows), or None without perturbation.
      copies: the perturbed copies' own :class:`Outcomes`, N * K rows (copy k of trial i
        at row i * K + k), or None.
      engine: what ran the trials: "mujoco" (MuJoCo C), "mjx-jax" or "mjx-warp" (MJX's JAX
        implementation or MuJoCo Warp); None where unknown.
      traces: the step-by-step records of the trials asked for (``record=`` of
        :func:`mjxgrasp.evaluate` and of both engines), made by the engine that labelled them in the
        same run: :class:`mjxgrasp.trials.trace.TrialTrace` objects in row order, each naming its
        row (``index``); empty when none was asked for.
    """

    label: np.ndarray
    reason: np.ndarray
    time_held: np.ndarray
    slip: np.ndarray
    peak_force: np.ndarray
    final_pose: np.ndarray
    object: np.ndarray
    robustness: np.ndarray | None = None
    copies: "Outcomes | None" = None
    engine: str | None = None
    traces: tuple = ()

    def __post_init__(self):
        n = len(np.asarray(self.label))
        for name, shape in (("label", (n,)), ("reason", (n,)), ("time_held", (n,)), ("slip", (n,)),
                            ("peak_force", (n,)), ("final_pose", (n, 7)), ("object", (n,))):
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                fail(name, f"shape {shape}", f"shape {value.shape}")
            object.__setattr__(self, name, value)
        if self.robustness is not None:
            rob = np.asarray(self.robustness, np.float64)
            if rob.shape != (n,):
                fail("robustness", f"shape {(n,)}", f"shape {rob.shape}")
            object.__setattr__(self, "robustness", rob)
        if self.copies is not None and (not isinstance(self.copies, Outcomes) or len(self.copies) % max(n, 1)):
            fail("copies", f"Outcomes with a multiple of {n} rows", repr(self.copies)[:80])
        for name, names in (("label", LABELS), ("reason", REASONS)):
            codes = getattr(self, name)
            if codes.size and (not np.issubdtype(codes.dtype, np.integer) or codes.min() < 0
                               or codes.max() >= len(names)):
                fail(name, f"integer codes 0 to {len(names) - 1} ({', '.join(map(repr, names))})",
                     f"{codes.dtype} values {np.unique(codes)[:5].tolist()}")
        if self.object.size and (not np.issubdtype(self.object.dtype, np.integer) or self.object.min() < -1):
            fail("object", "integer object indices, -1 for none", f"{self.object.dtype} values {np.unique(self.object)[:5].tolist()}")
        traces = tuple(self.traces)
        rows = [getattr(t, "index", None) for t in traces]
        if not all(isinstance(r, int) and 0 <= r < n for r in rows) or len(set(rows)) != len(rows):
            fail("traces", f"TrialTrace objects of distinct rows from 0 to {n - 1}", f"rows {rows}")
        object.__setattr__(self, "traces", traces)
        bad = (self.label == INVALID) != (self.reason != NONE)
        if np.any(bad):
            fail("reason", "a reason exactly for the invalid trials", f"{int(bad.sum())} mismatches")

    def __len__(self) -> int:
        return int(self.label.shape[0])

    @property
    def names(self) -> list[str]:
        """Label names, one per trial ("invalid: no contact" etc. for invalid ones)."""
        return [LABELS[lab] + (f": {REASONS[r]}" if r else "") for lab, r in zip(self.label, self.reason)]

    def counts(self) -> dict[str, int]:
        """Number of held, dropped and invalid trials."""
        return {name: int(np.sum(self.label == code)) for code, name in enumerate(LABELS)}

    def with_robustness(self, copies: "Outcomes", valid: np.ndarray) -> "Outcomes":
        """These outcomes with ``copies`` (N * K rows) attached and :attr:`robustness` computed from them."""
        k = len(copies) // max(len(self), 1)
        held = (copies.label == HELD).reshape(len(self), k)
        return replace(self, robustness=np.where(valid, held.sum(axis=1) / max(k, 1), np.nan), copies=copies)

    def take(self, rows) -> "Outcomes":
        """The outcomes of ``rows`` (indices or a bool mask), without robustness or copies (same
        engine); the traces of the rows taken come along, renumbered to their new rows."""
        order = np.arange(len(self))[rows]
        new_row = {int(old): new for new, old in enumerate(order.tolist())}
        traces = tuple(sorted((replace(t, index=new_row[t.index]) for t in self.traces if t.index in new_row),
                              key=lambda t: t.index))
        return Outcomes(self.label[rows], self.reason[rows], self.time_held[rows], self.slip[rows],
                        self.peak_force[rows], self.final_pose[rows], self.object[rows], engine=self.engine,
                        traces=traces)

    @classmethod
    def from_records(cls, records, *, engine: str | None = None) -> "Outcomes":
        """Outcomes from :meth:`to_records`' dicts (in row order), the inverse of it: label names
        back to codes, robustness None back to NaN (and robustness only where every record has
        the key); ``copies`` are not part of the records. A ValueError names a bad record."""
        records = list(records)
        label, reason = np.zeros(len(records), np.int8), np.zeros(len(records), np.int8)
        for i, r in enumerate(records):
            if not isinstance(r, dict) or not {"label", "object", "time_held", "slip", "peak_force", "final_pose"} <= set(r):
                fail("records", "dicts of Outcomes.to_records (label, object, time_held, slip, peak_force, final_pose)",
                     f"record {i}: {str(r)[:80]}")
            name, _, why = str(r["label"]).partition(": ")
            if name not in LABELS or why not in REASONS or (why != "") != (name == LABELS[INVALID]):
                fail("records", f"labels among {LABELS}, 'invalid' with a reason among {REASONS[1:]}",
                     f"record {i}: {r['label']!r}")
            label[i], reason[i] = LABELS.index(name), REASONS.index(why)
        robust = None
        if records and all("robustness" in r for r in records):
            robust = np.array([np.nan if r["robustness"] is None else float(r["robustness"]) for r in records])
        return cls(label, reason, np.array([float(r["time_held"]) for r in records]),
                   np.array([float(r["slip"]) for r in records]), np.array([float(r["peak_force"]) for r in records]),
                   np.array([r["final_pose"] for r in records], np.float64).reshape(len(records), 7),
                   np.array([int(r["object"]) for r in records], np.int16), robustness=robust, engine=engine)

    def to_records(self) -> list[dict]:
        """One JSON-ready dict per trial: label name, the trial's object (-1: none), seconds
        held, slip (m), peak force (N), final object pose, and robustness where computed (None on padding rows, which strict
        JSON has no NaN for)."""
        names = self.names
        robust = None if self.robustness is None else [None if np.isnan(r) else float(r) for r in self.robustness]
        return [{"row": i, "label": names[i], "object": int(self.object[i]), "time_held": float(self.time_held[i]),
                 "slip": float(self.slip[i]),
                 "peak_force": float(self.peak_force[i]), "final_pose": self.final_pose[i].tolist(),
                 **({"robustness": robust[i]} if robust is not None else {})}
                for i in range(len(self))]
