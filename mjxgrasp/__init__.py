"""mjxgrasp: GPU-vectorised, simulation-based grasp evaluation.

``import mjxgrasp as mg``. Units: metres, radians, pascals, newtons. Camera frame:
x right, y down, z forward. rerun is imported only by :mod:`mjxgrasp.log`.
"""

from .candidates.box_grasps import BoxHypotheses, box_grasps, box_hypotheses
from .candidates.boxes import BoxSet, decompose_boxes
from .camera import Camera, DepthFrame
from .trials.evaluate import Perturbation, evaluate
from .grasps import GraspSet, frames_from_approach
from .grippers import ParallelJaw, SuctionCup
from .world.noise import DepthNoise
from .world.objects import Object
from .outcomes import Outcomes
from .world.scene import Scene
from .candidates.suction import SuctionDetection, detect_suction, detect_suction_batch, suction_grasps
from .candidates.support import SupportPlane, SupportRemoval, fit_support_plane, remove_support, support_removal
from .candidates.wrench import ObjectEstimates, estimate_objects, rank_by_wrench, wrench_margin
from .jobs.dataset import Dataset
from .jobs.run import label
from .rankers.ranker import Ranker
from .picking import evaluate_picking

__version__ = "0.1.0"

__all__ = [
    "BoxHypotheses", "BoxSet", "Camera", "Dataset", "DepthFrame", "DepthNoise", "GraspSet", "Object", "ObjectEstimates", "Outcomes", "ParallelJaw", "Perturbation", "Ranker", "Scene", "SuctionCup", "SuctionDetection", "SupportPlane", "SupportRemoval",
    "box_grasps", "box_hypotheses", "decompose_boxes", "detect_suction", "detect_suction_batch", "estimate_objects", "evaluate", "evaluate_picking", "fit_support_plane", "frames_from_approach",
    "label", "rank_by_wrench", "remove_support", "suction_grasps", "support_removal", "wrench_margin",
]
