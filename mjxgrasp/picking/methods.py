"""The rows of a picking evaluation as candidate proposers: what a method sees and what it returns.

A method gets a :class:`View` of one scene state (the robot's depth frame, and the scene itself
only where the method is a simulated baseline that knows the true geometry) and returns its
ranked candidates (a compact :class:`mjxgrasp.GraspSet`, best first, world frame). Its
processing time is the wall time of :meth:`Method.propose` on JAX's default device, plus the
view's masking time for the methods that use the image; compiling is done by a first call on
the first view, outside the timing.

- ``suction``: :func:`mjxgrasp.suction_grasps` with the row's A, c, T, ray casting and pruning;
  with ``wrench = true`` reordered by :func:`mjxgrasp.candidates.wrench.rank_by_wrench` (the
  support plane: the view's, or fitted to the frame where the view has none).
- ``boxes``: box-face hypotheses (:func:`mjxgrasp.candidates.box_grasps.frame_box_grasps`), the
  seed's baseline ranking.
- ``ranker``: the paper heuristic's candidates (a cup; the row's heuristic settings) or the box
  faces' (a jaw), re-ranked by a fitted :class:`mjxgrasp.Ranker`.
- ``random``: :func:`mjxgrasp.candidates.uniform.uniform_grasps`, uniform random surface grasps
  of the true geometry, in draw order: the floor. No processing time.
- ``oracle``: proposes nothing itself; the protocol gives it the union of every other method's
  candidates and lets it pick by simulation (:mod:`mjxgrasp.picking.protocol`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..camera import DepthFrame
from ..grasps import GraspSet
from .config import MethodSpec, PickingConfig

__all__ = ["Method", "View", "make_methods"]


@dataclass(frozen=True)
class View:
    """What the methods see of one scene state.

    Attributes:
      scene: the :class:`mjxgrasp.Scene` (for the baselines that know the true geometry).
      frame: the overhead depth frame as the robot has it: masked to the objects by the
        render's segmentation (config ``mask = "objects"``), or by :func:`mjxgrasp.support_removal`
        with no segmentation at all (``mask = "support"``: support plane, container walls and rims).
      mask_seconds: the time the mask took (support removal; 0 for the segmentation).
      seed: the state's seed (noise, point subsets, random draws).
      support: with ``mask = "support"`` the fitted support plane, whose approach cone the
        suction heuristic applies (:func:`mjxgrasp.suction_grasps`); else None.
    """

    scene: object
    frame: DepthFrame
    mask_seconds: float
    seed: int
    support: object = None


class Method:
    """One row: ``spec`` (its :class:`~mjxgrasp.picking.config.MethodSpec`) and how it proposes."""

    uses_image = True

    def __init__(self, spec: MethodSpec, config: PickingConfig, gripper):
        self.spec, self.config, self.gripper = spec, config, gripper
        self._warm = False

    @property
    def name(self) -> str:
        return self.spec.name

    def candidates(self, view: View) -> GraspSet:
        """The ranked candidates of ``view`` (compact, best first, at most ``config.candidates``)."""
        raise NotImplementedError

    def propose(self, view: View) -> tuple[GraspSet, float]:
        """``(candidates, seconds)``: :meth:`candidates` and its processing time (module docstring);
        NaN seconds for a method without image processing."""
        if not self._warm:
            self.candidates(view)          # compile outside the timing
            self._warm = True
        t0 = time.perf_counter()
        grasps = self.candidates(view)
        seconds = time.perf_counter() - t0
        if not self.uses_image:
            return grasps, float("nan")
        return grasps, seconds + view.mask_seconds


class SuctionHeuristic(Method):
    def candidates(self, view: View) -> GraspSet:
        from ..candidates.suction import suction_grasps

        s, n = self.spec.heuristic, self.config.candidates
        grasps = suction_grasps(view.frame, self.gripper, A=s.A, c=s.c, T=s.T, ray_check=s.ray_check, prune=s.prune,
                                top_k=n, max_candidates=max(256, 2 * n), support=view.support).compact()
        return self._wrench_ranked(grasps, view) if self.spec.wrench and len(grasps) else grasps

    def _wrench_ranked(self, grasps: GraspSet, view: View) -> GraspSet:
        from ..candidates.support import fit_support_plane
        from ..candidates.wrench import estimate_objects, rank_by_wrench, wrench_margin

        support = view.support if view.support is not None else fit_support_plane(view.frame, seed=view.seed)
        objects = estimate_objects(view.frame, support)
        return rank_by_wrench(grasps, wrench_margin(grasps, objects, self.gripper, view.frame.camera.pose))


class BoxFaces(Method):
    def candidates(self, view: View) -> GraspSet:
        from ..candidates.box_grasps import frame_box_grasps

        hypotheses = frame_box_grasps(view.frame, self.gripper, seed=view.seed)[1]
        return hypotheses.grasps.take(hypotheses.kept).compact().top(self.config.candidates).compact()


class FittedRanker(Method):
    """A fitted ranker over the heuristic's candidates (cup) or the box faces' (jaw)."""

    def __init__(self, spec, config, gripper):
        from ..grippers import SuctionCup
        from ..rankers.ranker import Ranker

        super().__init__(spec, config, gripper)
        self.ranker = Ranker.load(spec.model)
        self.source = (SuctionHeuristic if isinstance(gripper, SuctionCup) else BoxFaces)(spec, config, gripper)

    def candidates(self, view: View) -> GraspSet:
        pool = self.source.candidates(view)
        if not pool.n_valid:
            return pool
        return self.ranker.rank(pool, view.frame, gripper=self.gripper).compact()


class UniformRandom(Method):
    uses_image = False

    def candidates(self, view: View) -> GraspSet:
        from ..candidates.uniform import uniform_grasps

        return uniform_grasps(view.scene, self.gripper, self.config.candidates, seed=view.seed).compact()


class Oracle(Method):
    """Picks from the other methods' candidates by simulation (the protocol does the picking)."""

    uses_image = False

    def candidates(self, view: View) -> GraspSet:
        return GraspSet(np.zeros((0, 3), np.float32), approach=np.zeros((0, 3), np.float32))


_KINDS = {"suction": SuctionHeuristic, "boxes": BoxFaces, "ranker": FittedRanker, "random": UniformRandom,
          "oracle": Oracle}


def make_methods(config: PickingConfig, gripper) -> list[Method]:
    """The config's rows as :class:`Method` objects, in config order."""
    return [_KINDS[spec.kind](spec, config, gripper) for spec in config.methods]
