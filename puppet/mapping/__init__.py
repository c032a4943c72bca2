"""Mapping: channels → calibrated, shaped, smoothed rig parameters."""

from puppet.mapping.bindings import Mapping

__all__ = ["Mapping"]
