"""Properties of merge's re-timing, on small synthetic takes (no pipeline)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from takes import RIG, ensure_station_driver

from puppet.config import load
from puppet.take.merge import merge_takes
from puppet.take.reader import read_take
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.writer import TakeWriter
from puppet.types import Sample

STAGE = (
    RIG
    + '\n[network]\nstage = "p"\n'
    + '\n[[devices]]\nname = "arms"\ndriver = "station"\n[devices.options]\nstation = "arms"\n'
)
STATION = RIG + '\n[network]\nstage = "p"\nstation = "arms"\n'


def _take(path: Path, config: str, tmp: Path, name: str) -> TakeWriter:
    cfg_path = tmp / f"{name}.toml"
    cfg_path.write_text(config)
    sk = load(cfg_path).skeleton()
    header = {"config": config, "config_path": str(cfg_path), "rig": skeleton_to_dict(sk),
              "dofs": list(sk.dof_names), "start_time": 0.0}  # fmt: skip
    return TakeWriter(path, header)


@settings(max_examples=25)
@given(
    offset=st.floats(-1e4, 1e4),
    drift_ppm=st.floats(-400, 400),
    n=st.integers(2, 40),
    pings=st.integers(1, 6),
)
def test_station_times_move_into_the_stage_clock(
    tmp_path_factory: pytest.TempPathFactory, offset: float, drift_ppm: float, n: int, pings: int
) -> None:
    ensure_station_driver()
    tmp = tmp_path_factory.mktemp("p")
    true = np.linspace(10.0, 12.0, n)  # when each sample arrived, stage clock

    def station_minus_stage(t_stage: np.ndarray) -> np.ndarray:
        return offset + drift_ppm * 1e-6 * (t_stage - 10.0)

    station = _take(tmp / "arms.mcap", STATION, tmp, "arms")
    local = true + station_minus_stage(true)
    for k, t in enumerate(local):
        station.raw("waldo", [Sample("waldo/1/position", float(k), None, float(t))])
    station.finish()
    stage = _take(tmp / "stage.mcap", STAGE, tmp, "stage")
    ping_t = np.linspace(9.5, 12.5, pings)
    for t in ping_t:  # the station driver's estimate: stage − station, µs, at stage times
        value = -float(station_minus_stage(np.array([t]))[0]) * 1e6
        stage.raw("arms", [Sample("arms/clock/offset_us", value, None, float(t))])
    stage.finish()
    merge_takes([str(tmp / "stage.mcap"), str(tmp / "arms.mcap")], tmp / "m.mcap")
    got = read_take(tmp / "m.mcap").raw
    t, v = got.series("arms/waldo/1/position")
    assert np.array_equal(v, np.arange(n, dtype=float))  # every sample, in order
    # piecewise-linear between pings, held beyond them: exact for a linear drift
    # inside the pings' span, within the drift over the held part outside it
    err = np.abs(t - true)
    inside = (true >= ping_t[0]) & (true <= ping_t[-1]) if pings > 1 else np.zeros(n, bool)
    slack = abs(drift_ppm) * 1e-6 * 3.0 + 1e-9 * max(1.0, abs(offset))
    assert np.all(err[inside] <= 1e-9 * max(1.0, abs(offset)) + 1e-9)
    assert np.all(err <= slack + 1e-9), (err.max(), slack)
