"""The collision's and the solver's options of a trial (TrialConfig.ccd_iterations, solver_tolerance)."""

from dataclasses import replace

import numpy as np

from mjxgrasp.trials.model import prepared_model
from mjxgrasp.trials.mujoco_engine import run_trials


def test_set_options_reach_the_model_and_unset_ones_keep_mujocos_defaults(small_set):
    scene, cup, _, _, config = small_set
    own, _ = prepared_model(scene, cup, config)
    assert (own.opt.ccd_iterations, own.opt.tolerance) == (35, 1e-8)          # MuJoCo's defaults
    tuned, _ = prepared_model(scene, cup, replace(config, ccd_iterations=12, solver_tolerance=1e-5))
    assert (tuned.opt.ccd_iterations, tuned.opt.tolerance) == (12, 1e-5)
    again, _ = prepared_model(scene, cup, config)                               # the cached model is not altered
    assert (again.opt.ccd_iterations, again.opt.tolerance) == (35, 1e-8)


def test_options_within_convergence_keep_the_labels_and_a_single_ccd_iteration_finds_no_contact(small_set):
    """A cup lifting a box and a can off a table. GJK / EPA between a few convex hulls converge in
    far fewer than 12 iterations, and a solve stopped at 1e-5 instead of 1e-8 moves the contact
    forces by a fraction of a newton: the labels stay, the slips move by well under a millimetre.
    One GJK iteration gives a single support point's separating estimate, never a penetration:
    the lip meets nothing."""
    scene, cup, grasps, scales, config = small_set
    base = run_trials(scene, grasps, cup, config, scales=scales, workers=1)
    tuned = run_trials(scene, grasps, cup, replace(config, ccd_iterations=12, solver_tolerance=1e-5),
                       scales=scales, workers=1)
    assert base.names == tuned.names == ["held"] * len(grasps)
    np.testing.assert_allclose(tuned.slip, base.slip, atol=2e-4)
    blind = run_trials(scene, grasps, cup, replace(config, ccd_iterations=1), scales=scales, workers=1)
    assert blind.names == ["invalid: no contact"] * len(grasps)
