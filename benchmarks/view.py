"""Viewer benchmarks: headless frame rate, frame time, and what the viewer costs the loop.

Keys (``puppet bench view --json``):

* ``view_fps_720p`` — frames per second drawing the demo rig with a ≥ 20k
  triangle skinned mesh at 1280×720 offscreen (EGL), HUD included, draw +
  finish (no read-back); ``view_triangles`` is the mesh's triangle count.
* ``render_ms_p50`` / ``render_ms_p99`` — per-frame time of that run.
* ``loop_lateness_us_p99_without_view`` / ``loop_lateness_us_p99_with_view``
  — the demo daemon's loop lateness p99, first alone, then with the viewer
  (its own process, offscreen 720p at its 60 fps cap, the demo mesh) drawing
  the loop's mailbox; ``loop_lateness_ratio_with_view`` is their ratio (the
  issue's bound: ≤ 1.2). Both are measured in the same run on the same machine.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

DEMO = Path(__file__).resolve().parents[1] / "configs" / "demo.toml"
SIZE = (1280, 720)


def _fps(config: Any, frames: int) -> dict[str, float]:
    from puppet.sink import Mailbox
    from puppet.view.config import DEFAULT
    from puppet.view.headless import egl_context
    from puppet.view.mesh import resolution_for
    from puppet.view.proc import frame_summary
    from puppet.view.viewer import Viewer

    skeleton = config.skeleton()
    res = resolution_for(skeleton, 20_000)
    gl = egl_context()
    viewer = Viewer(gl, skeleton, DEFAULT, mesh_resolution=res)
    viewer.mode = viewer.mode.ORBIT
    fbo = gl.framebuffer(
        color_attachments=[gl.renderbuffer(SIZE, 4)], depth_attachment=gl.depth_renderbuffer(SIZE)
    )
    mailbox = Mailbox()
    times = []
    for k in range(frames + 3):
        t0 = time.perf_counter()
        viewer.draw(mailbox, SIZE, fbo)
        gl.finish()
        if k >= 3:  # the first frames compile shaders and fill caches
            times.append(time.perf_counter() - t0)
    summary = frame_summary(times)
    tris = viewer.renderer.mesh.n_triangles if viewer.renderer.mesh else 0
    gl.release()
    return {
        "view_fps_720p": round(summary["fps_capable"], 1),
        "view_triangles": tris,
        "render_ms_p50": round(summary["render_ms_p50"], 2),
        "render_ms_p99": round(summary["render_ms_p99"], 2),
    }


def _lateness_p99(config: Any, seconds: float, with_view: bool, warmup: float) -> float:
    from puppet.daemon import Daemon

    daemon = Daemon(config)
    daemon.start()
    stop = threading.Event()
    viewer = None
    try:
        if with_view:
            from puppet.view.proc import ViewerProcess

            viewer = ViewerProcess(daemon.mailbox, daemon.sink_context(),
                                   stats=daemon.loop.stats.summary, mode="offscreen", size=SIZE)  # fmt: skip
            thread = threading.Thread(target=viewer.run, args=(stop,), daemon=True)
            thread.start()
        time.sleep(warmup)  # mocks settle; the viewer process imports and compiles
        lateness = daemon.loop.stats.lateness
        start = lateness.n
        time.sleep(seconds)
        end = lateness.n
        values = lateness.buf[start:end] if end <= len(lateness.buf) else lateness.values()
    finally:
        stop.set()
        if viewer is not None:
            thread.join(10)
        daemon.stop()
    return float(np.percentile(values, 99) * 1e6) if len(values) else float("nan")


def run(quick: bool = False) -> dict[str, float | int]:
    from puppet.config import load

    config = load(DEMO)
    out: dict[str, float | int] = {}
    out.update(_fps(config, 10 if quick else 60))
    # Alternate runs without and with the viewer so a change in the machine's load
    # (other work on a shared host) hits both sides alike; report the medians.
    seconds, warmup, reps = (1.5, 1.5, 1) if quick else (5.0, 2.0, 2)
    without, with_view = [], []
    for _ in range(reps):
        without.append(_lateness_p99(config, seconds, False, 0.5))
        with_view.append(_lateness_p99(config, seconds, True, warmup))
    a, b = float(np.median(without)), float(np.median(with_view))
    out["loop_lateness_us_p99_without_view"] = round(a, 1)
    out["loop_lateness_us_p99_with_view"] = round(b, 1)
    out["loop_lateness_ratio_with_view"] = round(b / a, 2) if a > 0 else 0.0
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv)))
