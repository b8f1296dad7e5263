"""Grasp candidates: the suction heuristic on depth images (:mod:`.suction`, the support plane of
:mod:`.support`) and box-derived grasps from point clouds (:mod:`.boxes`, :mod:`.box_grasps`)."""
