"""Bake a take's solved joints into reduced keys, and write them out."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet.anim.reduce import Keys, Reduction, reduce_channels
from puppet.errors import TakeError
from puppet.rig.skeleton import DofKind
from puppet.take.reader import Take


@dataclass(frozen=True)
class TakeReduction:
    """Rotation dofs reduced in degrees, translation dofs in metres."""

    rotations: Reduction
    translations: Reduction
    rotation_dofs: tuple[str, ...]

    @property
    def keys(self) -> dict[str, Keys]:
        return {**self.rotations.keys, **self.translations.keys}

    @property
    def n_keys(self) -> int:
        return self.rotations.n_keys + self.translations.n_keys

    @property
    def samples(self) -> int:
        return self.rotations.samples + self.translations.samples

    def summary(self) -> dict[str, float | int]:
        """The ``puppet take reduce --json`` object."""
        return {
            "keys": self.n_keys,
            "samples": self.samples,
            "ratio": self.samples / max(self.n_keys, 1),
            "max_err_deg": self.rotations.max_error,
            "rms_err_deg": self.rotations.rms_error,
        }

    def values_rad(self, name: str, times: np.ndarray) -> np.ndarray:
        """A dof's reduced curve at ``times``, in the take's units (rad / m)."""
        v = self.keys[name].curve()(times)
        return np.radians(v) if name in self.rotation_dofs else v


def reduce_take(take: Take, tolerance_deg: float, tolerance_m: float = 0.001) -> TakeReduction:
    if len(take.times) == 0:
        raise TakeError(f"{take.path}: no solved frames to reduce")
    skeleton = take.skeleton()
    rot: dict[str, np.ndarray] = {}
    trans: dict[str, np.ndarray] = {}
    for i, name in enumerate(take.dofs):
        column = take.q[:, i]
        if skeleton.dof_kind[skeleton.dof_index[name]] == DofKind.ROTATION:
            # Unwrap: a ±180° Euler flip is the same rotation, not a jump to fit.
            rot[name] = np.degrees(np.unwrap(column))
        else:
            trans[name] = column
    t = take.times
    rotations = reduce_channels(t, rot, dict.fromkeys(rot, tolerance_deg))
    translations = reduce_channels(t, trans, dict.fromkeys(trans, tolerance_m))
    return TakeReduction(rotations, translations, tuple(rot))


def keys_to_json(red: TakeReduction) -> dict[str, Any]:
    channels = {}
    for name, k in red.keys.items():
        channels[name] = {
            "unit": "deg" if name in red.rotation_dofs else "m",
            "times": k.times.tolist(),
            "values": k.values.tolist(),
            "in_tangents": k.in_tangents.tolist(),
            "out_tangents": k.out_tangents.tolist(),
        }
    return {"interpolation": "hermite", "tangents": "units per second", "channels": channels}


def write_keys(red: TakeReduction, path: Path) -> None:
    path.write_text(json.dumps({"summary": red.summary(), **keys_to_json(red)}, indent=1))
