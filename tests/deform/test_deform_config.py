"""The [[deform]] section: clear errors (file, key, expected), targets for bindings, routing."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from puppet.config import load
from puppet.deform.config import DeformSection
from puppet.pipeline import Pipeline
from puppet.types import Sample
from tests.configs import error_of, write

BASE = """
[[rig.joints]]
name = "root"
kind = "ball"
[[rig.joints]]
name = "head"
parent = "root"
kind = "ball"
offset = [0, 1, 0]

[[devices]]
name = "sig"
driver = "signal"
[devices.options]
channels = [{ name = "a", kind = "sine" }]
"""

LATTICE = """
[[deform]]
name = "squash"
joint = "head"
size = [0.3, 0.3, 0.3]
preset = "squash"
"""


def test_a_lattice_loads_with_its_defaults(tmp_path: Path) -> None:
    cfg = load(write(tmp_path, BASE + LATTICE))
    section = cfg.sections["deform"]
    assert isinstance(section, DeformSection)
    spec = section.lattices[0]
    assert (spec.degree, spec.axis, spec.anchor, spec.rest_amount) == (
        (3, 3, 3),
        "y",
        "center",
        1.0,
    )
    assert dict(section.binding_targets()) == {"deform.squash.amount": 1.0}


@pytest.mark.parametrize(
    "change,key,expected",
    [
        ('joint = "hed"', "deform[0].joint", "did you mean 'head'"),
        ('preset = "squish"', "deform[0].preset", "squash"),
        ("size = [0.3, 0.0, 0.3]", "deform[0].size[1]", "a positive length"),
        ("degree = [3, 4, 3]", "deform[0].degree[1]", "a degree from 1 to 3"),
        ('axis = "w"', "deform[0].axis", "'x'"),
        ('name = "a.b"', "deform[0].name", "without '.'"),
        ("amout = 1.0", "deform[0].amout", "did you mean 'amount'"),
    ],
)
def test_errors_name_the_file_the_key_and_what_was_expected(
    tmp_path: Path, change: str, key: str, expected: str
) -> None:
    field = change.split(" = ")[0]
    lines = [ln for ln in LATTICE.splitlines() if not ln.startswith(f"{field} =")]
    msg = error_of(tmp_path, BASE + "\n".join([*lines, change]) + "\n")
    assert "c.toml" in msg and key in msg and expected in msg, msg


def test_a_missing_key_and_duplicate_names_are_reported(tmp_path: Path) -> None:
    no_size = "\n".join(ln for ln in LATTICE.splitlines() if not ln.startswith("size"))
    assert "deform[0].size" in error_of(tmp_path, BASE + no_size + "\n")
    assert "deform[1].name" in error_of(tmp_path, BASE + LATTICE + LATTICE)


def test_a_binding_to_a_misspelt_deform_target_gets_a_did_you_mean(tmp_path: Path) -> None:
    binding = '[[bindings]]\ntarget = "deform.squash.amout"\nchannel = "sig/a"\n'
    msg = error_of(tmp_path, BASE + LATTICE + binding)
    assert "bindings[0].target" in msg and "deform.squash.amount" in msg, msg


def test_a_binding_to_a_deform_amount_reaches_the_ticks_targets(tmp_path: Path) -> None:
    binding = textwrap.dedent(
        """
        [[bindings]]
        target = "deform.squash.amount"
        channel = "sig/a"
        calibrate = { in_min = -1.0, in_max = 1.0, out_min = 0.5, out_max = 1.5 }
        [[bindings]]
        target = "head.x"
        channel = "sig/a"
        """
    )
    cfg = load(write(tmp_path, BASE + LATTICE + binding))
    pipeline = Pipeline(cfg)
    k = pipeline.mapping.names.index("deform.squash.amount")
    i = pipeline.channels.index("sig/a")
    for value, expected in ((0.5, 1.25), (-1.0, 0.5)):
        pipeline.channels.update_many([Sample("sig/a", value, None, 0.0)])
        tick = pipeline.step(0.01)
        assert tick.targets[k] == pytest.approx(expected)  # a plain value: no degrees → radians
        assert tick.channels[i] == value
    # No dof moved but the bound one: the amount is no joint's.
    q = tick.q.copy()
    q[pipeline.skeleton.dof_index["head.x"]] = 0.0
    np.testing.assert_array_equal(q, pipeline.skeleton.rest_q)


def test_a_stale_deform_binding_rests_at_the_lattice_amount(tmp_path: Path) -> None:
    rest = LATTICE.replace('preset = "squash"', 'preset = "squash"\namount = 0.8')
    binding = '[[bindings]]\ntarget = "deform.squash.amount"\nchannel = "sig/a"\n'
    pipeline = Pipeline(load(write(tmp_path, BASE + rest + binding)))
    assert pipeline.mapping.rest[0] == pytest.approx(0.8)
