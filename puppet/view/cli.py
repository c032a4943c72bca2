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

from puppet.deform.config import DeformSection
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
    p.add_argument(
        "--camera",
        choices=["auto", "orbit", "path", "light"],
        default="auto",
        help="auto: the [view.path] if any, else the orbit camera framing the character "
        "wherever it is; orbit: [view.camera] as configured",
    )
    p.add_argument("--config", help="a config whose [view] section styles a take's render")
    p.add_argument("--bones", action="store_true", help="the bones preview only, no mesh")
    p.add_argument(
        "--aperture", type=_metres, help="lens aperture diameter in metres for depth of field "
        "(default: [view.dof] aperture; 0 = all sharp)",
    )  # fmt: skip
    p.add_argument("--focus", type=_metres, help="focus distance in metres (default: the camera's)")
    p.add_argument(
        "--rotation-interp", choices=["quat", "matrix"], default=None,
        help="how a [view.path] with rotation keys turns between them (default: the path's "
        "rotation_interp); matrix lerps the entries, which shrinks the view mid-way",
    )  # fmt: skip
    p.set_defaults(func=cmd_render)


def _metres(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres (a number), found {text!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite distance >= 0, found {text!r}")
    return value


@dataclass
class Source:
    skeleton: Skeleton
    section: ViewSection
    name: str
    poses: list[tuple[float, np.ndarray]]  # (time, world matrices)
    target_names: tuple[str, ...] = ()
    targets: list[np.ndarray | None] | None = None  # per pose: the tick's binding targets
    deform: DeformSection | None = None  # lattices the targets drive
    character: Any = None  # a figure from a [rig] file (puppet.character.Character)
    extent: np.ndarray | None = None  # joint positions over a whole take

    @property
    def bounds(self) -> np.ndarray:
        """What an ``auto`` camera frames: the whole take, else the frames rendered
        (one camera for every frame of a take, whichever times are rendered)."""
        if self.extent is not None:
            return self.extent
        return np.concatenate([world[:, :3, 3] for _, world in self.poses])


def _deform_of(config: Any) -> DeformSection | None:
    section = config.sections.get("deform") if hasattr(config, "sections") else None
    return section if isinstance(section, DeformSection) else None


def _take_deform(header: dict[str, Any], path: Path, skeleton: Skeleton) -> DeformSection | None:
    """The lattices of the config a take was recorded with (its header keeps the text)."""
    import tomllib

    from puppet.config.schema import Where
    from puppet.deform.config import parse_deform_section

    text = header.get("config")
    if not isinstance(text, str):
        return None
    try:
        table = tomllib.loads(text).get("deform")
    except tomllib.TOMLDecodeError:
        return None
    if table is None:
        return None
    return parse_deform_section(table, Where(f"{path} (recorded config)", "deform"), skeleton)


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
    deform = None
    if config_path:
        from puppet.config import load

        config = load(config_path)
        section, deform = _load_view(config), _deform_of(config)
    else:
        deform = _take_deform(take.header, path, skeleton)
    if len(take.times) == 0:
        raise PuppetError(f"take {path} has no solved poses")
    columns = [skeleton.dof_index.get(d) for d in take.dofs]
    pose = Pose(skeleton)
    fk = ForwardKinematics(skeleton)
    rel = take.times - take.times[0]

    def world_at(t: float) -> np.ndarray:
        pose.reset()
        for k, d in enumerate(columns):
            if d is not None:
                pose.q[d] = float(np.interp(t, rel, take.q[:, k]))
        fk.compute(pose)
        return pose.world.copy()

    poses = [(t, world_at(t)) for t in times]
    span = np.linspace(0.0, float(rel[-1]), min(len(rel), 200))
    extent = np.concatenate([world_at(float(t))[:, :3, 3] for t in span])
    targets: list[np.ndarray | None] = []
    trel = take.target_times - take.times[0]
    for t in times:
        if len(trel) == 0:
            targets.append(None)
            continue
        row = [np.interp(t, trel, take.targets[:, k]) for k in range(take.targets.shape[1])]
        targets.append(np.array(row, dtype=float))
    from puppet.character.export import character_of_take

    character = character_of_take(take.header)  # a take puppeted on a character file draws it
    names = tuple(take.target_names)
    return Source(skeleton, section, path.stem, poses, names, targets, deform, character, extent)


def _from_config(path: str, times: list[float]) -> Source:
    from puppet.config import load

    config = load(path)
    skeleton = config.skeleton()
    section = _load_view(config)
    deform = _deform_of(config)
    names = tuple(b.target for b in config.bindings)
    character = config.sections.get("character")
    if max(times) <= 0.0:
        world = rest_world(skeleton)
        poses0 = [(t, world) for t in times]
        return Source(skeleton, section, Path(path).stem, poses0, names, None, deform, character)
    from puppet.daemon import Daemon

    # Run the daemon on its (mock) devices in real time and sample the mailbox.
    daemon = Daemon(config)
    poses: list[tuple[float, np.ndarray]] = []
    targets: list[np.ndarray | None] = []
    daemon.start()
    try:
        start = time.perf_counter()
        for t in times:
            time.sleep(max(0.0, start + t - time.perf_counter()))
            tick = daemon.mailbox.get()
            poses.append((t, rest_world(skeleton) if tick is None else tick.world.copy()))
            targets.append(None if tick is None else tick.targets.copy())
    finally:
        daemon.stop()
    return Source(skeleton, section, Path(path).stem, poses, names, targets, deform, character)


def _camera(
    source: Source, args: argparse.Namespace | str, t: float, world: np.ndarray, aspect: float
) -> Camera:
    """The frame's camera (``args``: the options, or just a ``--camera`` mode), with the
    lens (aperture, focus) that the options set."""
    if isinstance(args, str):
        args = argparse.Namespace(camera=args)
    cam = _lens_camera(source, args, t, world, aspect)
    aperture = getattr(args, "aperture", None)
    cam.aperture = source.section.dof.aperture if aperture is None else aperture
    focus = getattr(args, "focus", None)
    if focus is not None:
        cam.focus(focus)
    return cam


def _lens_camera(
    source: Source, args: argparse.Namespace, t: float, world: np.ndarray, aspect: float
) -> Camera:
    section = source.section
    mode = args.camera
    path = section.camera_path(getattr(args, "rotation_interp", None))
    if mode == "light":
        return section.make_light().eye_view()
    if mode == "path" or (mode == "auto" and path is not None):
        if path is None:
            raise PuppetError("--camera path needs a [view.path] section in the config")
        follow = section.path.follow if section.path else None
        subject = world[source.skeleton.index[follow], :3, 3] if follow else None
        return path.camera(t, subject)
    orbit = section.orbit_camera()
    if mode == "auto":  # frame the character wherever the take or pose puts it
        return orbit.framing(source.bounds, aspect).camera()
    return orbit.camera()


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
    figure = source.character is not None and not args.bones
    mesh = (
        None
        if args.bones or figure
        else character_mesh(source.skeleton, section.resolution or MESH_RESOLUTION)
    )
    off = OffscreenRenderer(source.skeleton, mesh, size)
    if figure:
        from puppet.view.character import CharacterDrawer

        off.renderer.character = CharacterDrawer(off.ctx, source.character, source.skeleton)
    layers = off.renderer.layers
    layers.mesh = section.mesh and not args.bones
    layers.bones, layers.grid, layers.axes = section.bones, section.grid, section.axes
    off.renderer.light = section.make_light()
    off.renderer.dof_max_blur_px = section.dof.max_blur_px
    deformer = None
    if mesh is not None and source.deform is not None and source.deform.lattices:
        from puppet.deform.mesh import MeshDeformer

        deformer = MeshDeformer(
            mesh.positions, mesh.normals, source.deform, rest_world(source.skeleton),
            source.skeleton.index,
        )  # fmt: skip
        slots = deformer.slots(source.target_names)
    from puppet.progress import progress

    written = []
    frames = source.poses if args.frames is None else progress(source.poses, "render", unit="frame")
    for k, (t, world) in enumerate(frames):
        if deformer is not None:
            values = source.targets[k] if source.targets is not None else None
            off.renderer.update_mesh(*deformer.apply(deformer.amounts(values, slots)))
        values = source.targets[k] if source.targets is not None else None
        shapes = {
            name: float(values[i])
            for i, name in enumerate(source.target_names)
            if values is not None and name.startswith(("shape.", "expr.")) and i < len(values)
        }
        camera = _camera(source, args, t, world, size[0] / size[1])
        pixels = off.frame(Scene(world, shapes=shapes), camera)
        out = args.out if args.frames is None else args.frames / f"frame_{k:05d}.png"
        save_png(pixels, out)
        written.append(out)
    off.release()
    return written
