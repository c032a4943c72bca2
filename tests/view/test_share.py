"""The shared-memory tick block between the daemon and the viewer process (no GL)."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.loop import LoopStats
from puppet.types import DeviceStatus, Health
from puppet.view.proc import Update, _ChildSource, _loop_stats
from puppet.view.share import SEQ, TickReader, TickWriter


def _tick_arrays(
    rng: np.random.Generator, n_joints: int, n_targets: int, n_channels: int
) -> tuple[np.ndarray, ...]:
    world = rng.normal(size=(n_joints, 4, 4))
    return (
        world,
        rng.normal(size=n_targets),
        rng.normal(size=n_channels),
        rng.random(n_channels) > 0.5,
    )


@settings(max_examples=25, deadline=None)
@given(
    st.integers(1, 30), st.integers(0, 20), st.integers(0, 50), st.integers(0, 2**31),
)  # fmt: skip
def test_a_read_returns_what_was_written(nj: int, nt: int, nc: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    world, targets, channels, fresh = _tick_arrays(rng, nj, nt, nc)
    writer = TickWriter()
    try:
        layout = writer.write(7, 1.25, world, targets, channels, fresh)
        assert layout is not None
        reader = TickReader(layout)
        got = reader.read()
        assert got is not None
        assert (got.index, got.time) == (7, 1.25)
        np.testing.assert_allclose(got.world, world.astype(np.float32))
        np.testing.assert_array_equal(got.targets, targets)
        np.testing.assert_array_equal(got.channels, channels)
        np.testing.assert_array_equal(got.fresh, fresh)
        assert got.fresh.dtype == bool
        assert reader.read() is None  # nothing new since
        reader.close()
    finally:
        writer.close()


def test_a_read_during_a_write_is_refused_and_copies_are_private() -> None:
    writer = TickWriter()
    world, targets, channels, fresh = _tick_arrays(np.random.default_rng(1), 3, 2, 4)
    try:
        layout = writer.write(1, 0.0, world, targets, channels, fresh)
        assert layout is not None
        reader = TickReader(layout)
        views = writer._views
        assert views is not None
        views.header[SEQ] += 1  # as if the writer were half way through a copy
        assert reader.read() is None
        views.header[SEQ] -= 1
        got = reader.read()
        assert got is not None
        assert writer.write(2, 0.1, world * 2, targets, channels, fresh) is None  # same block
        np.testing.assert_allclose(got.world, world.astype(np.float32))  # not a view
        got2 = reader.read()
        assert got2 is not None and got2.index == 2
        reader.close()
    finally:
        writer.close()


def test_new_shapes_make_a_new_block() -> None:
    writer = TickWriter()
    rng = np.random.default_rng(2)
    try:
        first = writer.write(1, 0.0, *_tick_arrays(rng, 3, 2, 4))
        second = writer.write(2, 0.0, *_tick_arrays(rng, 3, 2, 6))
        assert first is not None and second is not None
        assert first.name != second.name and second.n_channels == 6
        with pytest.raises(FileNotFoundError):
            TickReader(first)  # the old block is unlinked
    finally:
        writer.close()


def test_loop_stats_travel_as_rings_and_give_the_same_summary() -> None:
    stats = LoopStats(250.0, ticks=900, overruns=3, started=10.0, last_tick=13.6)
    rng = np.random.default_rng(3)
    for v in rng.exponential(1e-4, 900):
        stats.lateness.add(float(v))
        stats.work.add(float(v) / 2)
    assert _loop_stats(stats.summary) is stats
    assert _loop_stats(lambda: {}) is None
    writer = TickWriter(len(stats.lateness.buf))
    try:
        layout = writer.write(1, 0.0, *_tick_arrays(rng, 2, 1, 1), stats=stats)
        assert layout is not None
        reader = TickReader(layout)
        got = reader.read(with_stats=True)
        assert got is not None and got.stats is not None
        assert got.stats.summary() == stats.summary()
        writer.write(2, 0.0, *_tick_arrays(rng, 2, 1, 1))  # no stats this time
        again = reader.read(with_stats=True)
        assert again is not None and again.stats is None  # only new stats are rebuilt
        reader.close()
    finally:
        writer.close()


def test_the_child_source_builds_ticks_from_the_block_and_the_pipe() -> None:
    parent, child = mp.Pipe()
    source = _ChildSource(child)
    writer = TickWriter()
    rng = np.random.default_rng(4)
    status = DeviceStatus("waldo", "dynamixel", Health.OK, 0.0, "", 10, 0, 0, 200.0)
    try:
        layout = writer.write(5, 0.5, *_tick_arrays(rng, 2, 1, 3))
        parent.send(Update(layout, channel_names=("a", "b", "c"), devices=(status,)))
        source.drain()
        tick = source.mailbox.get()
        assert tick is not None and tick.index == 5
        assert source.names == ("a", "b", "c") and tick.devices == (status,)
        # Later ticks need no message at all.
        writer.write(6, 0.6, *_tick_arrays(rng, 2, 1, 3))
        source.drain()
        tick = source.mailbox.get()
        assert tick is not None and tick.index == 6 and tick.devices == (status,)
        parent.send(None)
        source.drain()
        assert source.closed
    finally:
        source.close()
        writer.close()
