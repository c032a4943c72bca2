"""Depth of field through EGL: what sits on the focal plane stays sharp, what lies away
from it blurs more the farther it is, the focus control moves the sharp plane, and an
aperture of 0 changes nothing."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.rig.skeleton import JointKind, JointSpec
from puppet.view.camera import Camera
from puppet.view.mesh import character_mesh
from puppet.view.renderer import Scene

pytestmark = pytest.mark.gl
W, H = 320, 240
EYE = np.array([0.0, 1.0, 3.2])
# three posts: on the focal plane (3.2 m from the eye), 2.5 m and 6 m behind it
POSTS = {"near": (-0.5, 0.0), "mid": (0.0, -2.5), "far": (0.9, -6.0)}


def posts() -> Skeleton:
    joints = [JointSpec("root", None, (0.0, 0.0, 0.0), JointKind.FREE)]
    for name, (x, z) in POSTS.items():
        joints.append(JointSpec(f"{name}0", "root", (x, 0.6, z), JointKind.BALL))
        joints.append(JointSpec(f"{name}1", f"{name}0", (0.0, 0.4, 0.0), JointKind.BALL))
        joints.append(JointSpec(f"{name}2", f"{name}1", (0.0, 0.4, 0.0), JointKind.BALL))
    return Skeleton(joints)


SK = posts()


@pytest.fixture(scope="module")
def offscreen() -> Iterator[object]:
    try:
        from puppet.view.headless import OffscreenRenderer

        r = OffscreenRenderer(SK, character_mesh(SK, 2), (W, H))
    except Exception as exc:  # no EGL / no GL 3.3 on this machine
        pytest.skip(f"no EGL OpenGL context: {exc}")
    layers = r.renderer.layers
    layers.grid = layers.axes = layers.bones = layers.targets = False
    yield r
    r.release()


def _world() -> np.ndarray:
    pose = Pose(SK)
    ForwardKinematics(SK).compute(pose)
    return pose.world.copy()


def camera(aperture: float = 0.0, focus: float | None = None) -> Camera:
    cam = Camera.looking_at(EYE, np.array([0.0, 1.0, 0.0]), fov_y=45.0)
    cam.aperture = aperture
    if focus is not None:
        cam.focus(focus)
    return cam


def energy(img: np.ndarray, name: str, world: np.ndarray) -> float:
    """Gradient energy of the picture around one post's upper bone (its edges' sharpness)."""
    cam = camera()
    top, mid = (cam.project(world[SK.index[f"{name}{k}"], :3, 3][None], W, H)[0] for k in (2, 1))
    x, y0, y1 = int(top[0]), int(top[1]) - 4, int(mid[1])
    gray = img.astype(float).mean(axis=-1)[y0:y1, x - 9 : x + 10]
    return float((np.diff(gray, axis=0) ** 2).sum() + (np.diff(gray, axis=1) ** 2).sum())


def ratios(offscreen, aperture: float, focus: float | None = None) -> dict[str, float]:  # type: ignore[no-untyped-def]
    world = _world()
    sharp = offscreen.frame(Scene(world), camera())
    soft = offscreen.frame(Scene(world), camera(aperture, focus))
    return {n: energy(soft, n, world) / energy(sharp, n, world) for n in POSTS}


def test_the_focal_plane_stays_sharp_and_blur_grows_with_distance_from_it(offscreen) -> None:  # type: ignore[no-untyped-def]
    r = ratios(offscreen, aperture=0.2)
    assert r["near"] > 0.95  # on the focal plane
    assert r["far"] < r["mid"] < 0.6  # behind it: the farther, the softer
    assert r["far"] < 0.25


def test_the_focus_control_moves_the_sharp_plane(offscreen) -> None:  # type: ignore[no-untyped-def]
    far = float(np.linalg.norm(EYE - np.array([0.9, 1.8, -6.0])))
    r = ratios(offscreen, aperture=0.2, focus=far)
    assert r["far"] > 0.95
    assert r["near"] < r["mid"] < 0.7


def test_aperture_zero_changes_nothing(offscreen) -> None:  # type: ignore[no-untyped-def]
    world = _world()
    a = offscreen.frame(Scene(world), camera())
    b = offscreen.frame(Scene(world), camera(0.0, focus=9.0))
    assert np.array_equal(a, b)


def test_puppet_render_takes_the_aperture_and_focus(tmp_path: Path) -> None:
    import subprocess

    demo = Path(__file__).resolve().parents[2] / "configs" / "demo.toml"
    if not demo.exists():
        pytest.skip("configs/demo.toml not present")
    images: list[np.ndarray] = []
    for extra in ([], ["--aperture", "0"], ["--aperture", "0.3", "--focus", "0.5"]):
        out = tmp_path / f"f{len(images)}.png"
        cmd = [sys.executable, "-m", "puppet.cli", "render", str(demo), "--out", str(out),
               "--size", "160x120", *extra]  # fmt: skip
        subprocess.run(cmd, check=True, timeout=120, capture_output=True)
        from PIL import Image

        images.append(np.asarray(Image.open(out)).astype(float))
    assert np.array_equal(images[0], images[1])  # the demo has no [view.dof]: all sharp
    grad = [float((np.diff(im.mean(axis=-1), axis=1) ** 2).sum()) for im in images]
    assert grad[2] < 0.7 * grad[0]  # focused half a metre away: the figure blurs


def test_the_viewers_cinematic_cameras_carry_the_configured_lens(offscreen) -> None:  # type: ignore[no-untyped-def]
    from puppet.config.schema import Where
    from puppet.view.config import parse_view_section
    from puppet.view.viewer import CameraMode, Viewer

    orbit = {"target": [0.0, 1.0, 0.0], "distance": 3.2, "yaw_deg": 0.0, "tilt_deg": 0.0,
             "fov_deg": 45.0}  # fmt: skip
    table = {"dof": {"aperture": 0.2}, "camera": orbit, "grid": False, "axes": False,
             "bones": False, "targets": False}  # fmt: skip
    section = parse_view_section(table, Where("v.toml", "view"), SK)
    viewer = Viewer(offscreen.ctx, SK, section, mesh_resolution=2)
    assert viewer.camera().aperture == 0.0  # the orbit camera: all sharp
    viewer.set_mode(CameraMode.RIG)
    rig = viewer.camera()
    assert rig.aperture == 0.2  # the cinematic rig: the lens of [view.dof]
    np.testing.assert_allclose(rig.position, EYE, atol=1e-9)
    rig.focus(1.0)  # the focus control (the `,` key) pulls the sharp plane in
    fbo = offscreen.fbo
    viewer.show_hud = False
    viewer.draw(None, (W, H), fbo)
    near_focus = offscreen.read()
    rig.focus(3.2)
    viewer.draw(None, (W, H), fbo)
    on_subject = offscreen.read()
    world = _world()
    assert energy(near_focus, "near", world) < 0.5 * energy(on_subject, "near", world)
    viewer.renderer.release()
