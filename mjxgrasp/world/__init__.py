"""The simulated world: objects (:mod:`.objects`), scenes on their supports (:mod:`.scene`), depth
rendering (:mod:`.render`; batches on MuJoCo Warp's BVH renderer in :mod:`.render_warp`; analytic
primitives in :mod:`.synthetic`), the depth sensor's noise
(:mod:`.noise`) and the collision shapes MJX can collide (:mod:`.collision`)."""
