"""Batch labelling jobs: a config (:mod:`.config`) of scenes, grippers and candidate sources, split
into deterministic work units (:mod:`.units`), labelled into a dataset folder of Parquet shards
(:mod:`.shards`) and a manifest that makes the job resumable (:mod:`.run`, also reading a dataset back)."""
