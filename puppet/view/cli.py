"""``puppet render CONFIG_OR_TAKE --out frame.png [--time T] [--frames DIR]``: EGL, no display.

A config renders its rig at rest, or — with ``--time T`` — the pose the daemon
reached after running its (mock) devices for T seconds. A take (``.mcap``)
renders its recorded pose at T seconds from its start. ``--frames DIR`` writes
``frame_00000.png`` … at ``--fps`` over ``--duration`` (a take: its length).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError, PuppetError
from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import Skeleton
from puppet.view.camera import Camera
from puppet.view.config import DEFAULT, ViewSection
from puppet.view.mesh import rest_world


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "render", help="render a config's rig or a take to PNG, headless (EGL)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("source", help="a config (.toml) or a take (.mcap)")
    p.add_argument("--out", type=Path, help="output PNG for a single frame")
    p.add_argument("--time", type=float, default=0.0, help="seconds into the run / take")
    p.add_argument("--frames", type=Path, help="write a frame sequence into this folder")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of --frames")
    p.add_argument("--duration", type=float, help="length of --frames (default: take or 2 s)")
    p.add_argument("--size", default=None, help="WIDTHxHEIGHT (default: [view] width/height)")
    p.add_argument("--camera", choices=["auto", "orbit", "path", "light"], default="auto")
    p.add_argument("--config", help="a config whose [view] section styles a take's render")
    p.add_argument("--bones", action="store_true", help="the bones preview only, no mesh")
    p.set_defaults(func=cmd_render)


@dataclass
class Source:
    skeleton: Skeleton
    section: ViewSection
    name: str
    poses: list[tuple[float, np.ndarray]]  # (time, world matrices)


def _load_view(config: Any) -> ViewSection:
    section = config.sections.get("view") if hasattr(config, "sections") else None
    return section if isinstance(section, ViewSection) else DEFAULT


def _from_take(path: Path, times: list[float], config_path: str | None) -> Source:
    try:
        from puppet.take.reader import read_take
    except ImportError as exc:
        raise PuppetError(f"rendering a take needs puppet.take.reader: {exc}") from exc
    take = read_take(path)
    skeleton = take.skeleton()
    section = DEFAULT
    if config_path:
        from puppet.config import load

        section = _load_view(load(config_path))
    if len(take.times) == 0:
        raise PuppetError(f"take {path} has no solved poses")
    columns = [skeleton.dof_index.get(d) for d in take.dofs]
    pose = Pose(skeleton)
    fk = ForwardKinematics(skeleton)
    poses = []
    rel = take.times - take.times[0]
    for t in times:
        pose.reset()
        for k, d in enumerate(columns):
            if d is not None:
                pose.q[d] = float(np.interp(t, rel, take.q[:, k]))
        fk.compute(pose)
        poses.append((t, pose.world.copy()))
    return Source(skeleton, section, path.stem, poses)


def _from_config(path: str, times: list[float]) -> Source:
    from puppet.config import load

    config = load(path)
    skeleton = config.skeleton()
    section = _load_view(config)
    if max(times) <= 0.0:
        world = rest_world(skeleton)
        return Source(skeleton, section, Path(path).stem, [(t, world) for t in times])
    from puppet.daemon import Daemon

    # Run the daemon on its (mock) devices in real time and sample the mailbox.
    daemon = Daemon(config)
    poses: list[tuple[float, np.ndarray]] = []
    daemon.start()
    try:
        start = time.perf_counter()
        for t in times:
            time.sleep(max(0.0, start + t - time.perf_counter()))
            tick = daemon.mailbox.get()
            poses.append((t, rest_world(skeleton) if tick is None else tick.world.copy()))
    finally:
        daemon.stop()
    return Source(skeleton, section, Path(path).stem, poses)


def _camera(source: Source, mode: str, t: float, world: np.ndarray) -> Camera:
    section = source.section
    path = section.camera_path()
    if mode == "light":
        return section.make_light().eye_view()
    if mode == "path" or (mode == "auto" and path is not None):
        if path is None:
            raise PuppetError("--camera path needs a [view.path] section in the config")
        follow = section.path.follow if section.path else None
        subject = world[source.skeleton.index[follow], :3, 3] if follow else None
        return path.camera(t, subject)
    return section.orbit_camera().camera()


def _size(text: str | None, section: ViewSection) -> tuple[int, int]:
    if text is None:
        return section.width, section.height
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise PuppetError(f"--size: expected WIDTHxHEIGHT, found {text!r}") from None
    return w, h


def cmd_render(args: argparse.Namespace) -> int:
    if args.out is None and args.frames is None:
        print("error: give --out FRAME.png or --frames DIR", file=sys.stderr)
        return 2
    if args.frames is not None:
        duration = args.duration
        count = None if duration is None else max(1, round(duration * args.fps) + 1)
    else:
        count = 1
    src_path = Path(args.source)
    is_take = src_path.suffix == ".mcap" or src_path.name.endswith(".mcap.partial")
    try:
        if is_take:
            if count is None:
                from puppet.take.reader import read_take

                count = max(1, int(read_take(src_path).duration * args.fps) + 1)
            times = _times(args, count)
            source = _from_take(src_path, times, args.config)
        else:
            times = _times(args, count or max(1, int(2.0 * args.fps) + 1))
            source = _from_config(args.source, times)
        size = _size(args.size, source.section)
        written = _render(source, args, size)
    except PuppetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ConfigError) else 1
    for p in written[:3]:
        print(p)
    if len(written) > 3:
        print(f"… {len(written)} frames in {args.frames}")
    return 0


def _times(args: argparse.Namespace, count: int) -> list[float]:
    if args.frames is None:
        return [float(args.time)]
    return [float(args.time) + k / args.fps for k in range(count)]


def _render(source: Source, args: argparse.Namespace, size: tuple[int, int]) -> list[Path]:
    from puppet.view.headless import OffscreenRenderer, save_png
    from puppet.view.mesh import MESH_RESOLUTION, character_mesh
    from puppet.view.renderer import Scene

    section = source.section
    mesh = (
        None
        if args.bones
        else character_mesh(source.skeleton, section.resolution or MESH_RESOLUTION)
    )
    off = OffscreenRenderer(source.skeleton, mesh, size)
    layers = off.renderer.layers
    layers.mesh = section.mesh and not args.bones
    layers.bones, layers.grid, layers.axes = section.bones, section.grid, section.axes
    off.renderer.light = section.make_light()
    written = []
    for k, (t, world) in enumerate(source.poses):
        pixels = off.frame(Scene(world), _camera(source, args.camera, t, world))
        out = args.out if args.frames is None else args.frames / f"frame_{k:05d}.png"
        save_png(pixels, out)
        written.append(out)
    off.release()
    return written
