"""Physics labels: a grasp trial's protocol (:mod:`.protocol`), its per-step rules written once
(:mod:`.rules`, the vacuum's seal rays in :mod:`.vacuum`), the trial model (:mod:`.model`), the two
engines that run it (:mod:`.mujoco_engine`, MuJoCo C, the reference; :mod:`.mjx_engine`, MJX, with
:mod:`.mjx_contacts`), ``mg.evaluate`` (:mod:`.evaluate`) and step-by-step traces (:mod:`.trace`)."""
