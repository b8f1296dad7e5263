"""Packaged scene assets of mjxgrasp (MJCF and scene descriptions), shipped as ``mjxgrasp.scenes``."""

from importlib import resources

__all__ = ["path"]


def path(name: str):
    """Path-like to the packaged asset ``name`` (e.g. ``"table.xml"``)."""
    return resources.files(__name__).joinpath(name)
