"""The ``puppet take`` command line (a public contract) and re-solve."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from puppet.cli import main
from puppet.take.reader import read_take

REPO = Path(__file__).resolve().parents[2]
BVH = REPO / "puppet" / "data" / "bvh" / "freebvh-sample.bvh"


@pytest.fixture
def bvh_take(tmp_path: Path) -> Path:
    out = tmp_path / "free.mcap"
    assert main(["take", "import", str(BVH), str(out)]) == 0
    return out


def test_info_import_export(
    bvh_take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["take", "info", str(bvh_take), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 69 and info["source"] == "freebvh-sample.bvh"
    assert main(["take", "info", str(bvh_take)]) == 0
    assert "69 frames" in capsys.readouterr().out
    for suffix in (".bvh", ".gltf", ".glb"):
        assert main(["take", "export", str(bvh_take), str(tmp_path / f"o{suffix}")]) == 0
        assert (tmp_path / f"o{suffix}").stat().st_size > 0
    assert main(["take", "export", str(bvh_take), str(tmp_path / "o.txt")]) == 1


def test_reduce_json_contract(
    bvh_take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    out = tmp_path / "reduced.mcap"
    code = main(
        ["take", "reduce", str(bvh_take), "--tolerance-deg", "0.1", "--out", str(out), "--json"]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"keys", "samples", "ratio", "max_err_deg", "rms_err_deg", "max_err_mm"}
    assert 0 < result["max_err_mm"] < 20  # world joint positions, measured through FK
    assert isinstance(result["keys"], int) and isinstance(result["samples"], int)
    assert result["max_err_deg"] <= 0.1 and result["rms_err_deg"] <= result["max_err_deg"]
    assert result["ratio"] == pytest.approx(result["samples"] / result["keys"])
    # The reduced take, resampled from the keys, stays within the bound.
    a, b = read_take(bvh_take), read_take(out)
    rot = [i for i, d in enumerate(a.dofs) if not d.rsplit(".", 1)[-1].startswith("t")]
    diff = np.degrees(np.abs(np.unwrap(a.q[:, rot], axis=0) - b.q[:, rot]))
    assert diff.max() <= 0.1 + 1e-9
    keys = tmp_path / "keys.json"
    assert (
        main(["take", "reduce", str(bvh_take), "--tolerance-deg", "0.5", "--out", str(keys)]) == 0
    )
    data = json.loads(keys.read_text())
    assert data["summary"]["max_err_deg"] <= 0.5 and data["channels"]


def test_plot(bvh_take: Path, tmp_path: Path) -> None:
    png = tmp_path / "p.png"
    code = main(
        [
            "take",
            "plot",
            str(bvh_take),
            "mixamorig:Hips.ty",
            "mixamorig:LeftLeg.x",
            "--out",
            str(png),
        ]
    )
    assert code == 0 and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["take", "plot", str(bvh_take), "nope", "--out", str(png)]) == 1


def test_recover_command(
    bvh_take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = tmp_path / "crash"
    d.mkdir()
    from puppet.take.writer import TakeWriter

    full = read_take(bvh_take)
    w = TakeWriter(d / "x.mcap", full.header)
    for i, (t, row) in enumerate(zip(full.times, full.q)):
        w.solved(float(t), row, i)
        if i % 10 == 9:
            w.sync()
    partial = d / "x.mcap.partial"
    data = partial.read_bytes()
    w.abort()
    partial.write_bytes(data[: len(data) * 2 // 3])  # no summary, torn in the middle
    assert main(["take", "recover", str(d)]) == 0
    assert "x.mcap" in capsys.readouterr().out
    assert not partial.exists()
    take = read_take(d / "x.mcap")
    assert 0 < len(take.times) < len(full.times) and len(take.times) % 10 == 0
    assert np.array_equal(take.q, full.q[: len(take.times)])


@pytest.mark.slow
def test_record_then_resolve_reproduces_and_follows_new_config(tmp_path: Path) -> None:
    from puppet.config import load
    from puppet.daemon import Daemon
    from puppet.take.recorder import RecorderSink

    demo = REPO / "configs" / "demo.toml"
    cfg = load(demo)
    daemon = Daemon(cfg)
    rec = RecorderSink.for_directory(tmp_path / "takes", cfg, daemon.clock)
    daemon.add_sink(rec)
    daemon.run(1.0)
    assert rec.finished and rec.drops == 0 and rec.errors == 0
    take_path = rec.finished[0]
    same = tmp_path / "same.mcap"
    assert main(["take", "resolve", str(take_path), "--out", str(same)]) == 0
    a, b = read_take(take_path), read_take(same)
    assert a.q.shape == b.q.shape and np.allclose(a.q, b.q, atol=1e-9)
    assert len(b.raw.value) == len(a.raw.value)
    # A changed mapping: un-invert the inverted bindings → the new take follows it.
    text = demo.read_text()
    assert "invert = true" in text
    # Next to a copy of the configs, so the demo's relative paths (the DBC file) resolve.
    shutil.copytree(demo.parent, tmp_path / "configs")
    changed = tmp_path / "configs" / "changed.toml"
    changed.write_text(text.replace("invert = true", "invert = false"))
    new = tmp_path / "new.mcap"
    assert (
        main(["take", "resolve", str(take_path), "--config", str(changed), "--out", str(new)]) == 0
    )
    c = read_take(new)
    assert c.header["config"] != a.header["config"]
    assert not np.allclose(a.targets, c.targets)
