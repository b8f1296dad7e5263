"""The papers' evaluations in simulation: picking cycles of executed grasps, one row per method.

:func:`evaluate_picking` runs a config (:mod:`.config`: scenes, gripper, methods, protocol) through
the protocol (:mod:`.protocol`) and writes the tables (:mod:`.tables`), plots (:mod:`.plots`) and
recordings (:mod:`.recordings`); the CLI is ``mjxgrasp picking CONFIG --out DIR``.
"""

from .config import PRESETS, MethodSpec, PickingConfig, load_picking_config
from .run import PickingResult, evaluate_picking

__all__ = ["PRESETS", "MethodSpec", "PickingConfig", "PickingResult", "evaluate_picking", "load_picking_config"]
