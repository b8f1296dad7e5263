"""Public grasp datasets in and out: :mod:`.acronym` (ACRONYM's HDF5 grasp files), :mod:`.agreement`
(labels against a peer's) and :mod:`.antipodal` (the Coulomb check of a jaw grasp's contacts that
referees where they differ)."""
