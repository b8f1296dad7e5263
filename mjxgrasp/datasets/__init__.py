"""Public grasp datasets in and out: :mod:`.acronym` (ACRONYM's HDF5 grasp files)."""
