"""Camera paths from the config: Beta-spline keys, rotation keys turned by quaternions or
by matrices, and the lens's depth of field (aperture, circle of confusion)."""

from __future__ import annotations

import numpy as np
import pytest

from puppet.anim.curves import BetaSpline
from puppet.config.schema import Where
from puppet.errors import ConfigError
from puppet.rig import Skeleton
from puppet.view.camera import Camera
from puppet.view.config import parse_view_section
from puppet.view.dof import circle_of_confusion

W = Where("demo.toml", "view")
KEYS = [[0, 0, 1.5, 4], [2, 3, 2.0, 2], [4, 0, 1.0, -1], [6, -3, 1.5, 2]]


def test_a_beta_path_follows_the_beta_spline_of_its_keys(skeleton: Skeleton) -> None:
    table = {"path": {"position": KEYS, "interpolation": "beta",
                      "beta": {"bias": 2.0, "tension": 3.0}}}  # fmt: skip
    path = parse_view_section(table, W, skeleton).camera_path()
    assert path is not None
    keys = np.array(KEYS, dtype=float)
    ref = BetaSpline(keys[:, 0], keys[:, 1:], 2.0, 3.0)
    for t in (0.0, 0.7, 2.0, 3.3, 6.0):
        np.testing.assert_allclose(path.camera(t).position, ref(t), atol=1e-12)
    smooth = parse_view_section({"path": {"position": KEYS}}, W, skeleton).camera_path()
    assert smooth is not None  # Catmull-Rom goes through the inner keys, the Beta-spline near
    np.testing.assert_allclose(smooth.camera(2.0).position, keys[1, 1:], atol=1e-12)
    assert np.linalg.norm(path.camera(2.0).position - keys[1, 1:]) > 1e-3


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ({"interpolation": "beta", "beta": {"bias": 0.0}}, r"view\.path\.beta\.bias"),
        ({"beta": {"tension": -1.0}}, r"view\.path\.beta\.tension"),
        ({"interpolation": "bspline"}, r"view\.path\.interpolation"),
        ({"rotation_interp": "euler"}, r"view\.path\.rotation_interp"),
        (
            {"rotation": [[0, 0, 0, 0]], "look_at": [[0, 0, 1, 0]]},
            r"view\.path\.rotation.*not both",
        ),
        ({"rotation": [[1, 0, 0, 0], [0, 0, 0, 0]]}, r"view\.path\.rotation.*increasing"),
    ],
)
def test_bad_path_keys_are_one_line(skeleton: Skeleton, path: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ConfigError, match=message) as err:
        parse_view_section({"path": {"position": KEYS, **path}}, W, skeleton)
    assert "\n" not in str(err.value)


def test_matrix_interpolation_shrinks_the_camera_quaternions_do_not(skeleton: Skeleton) -> None:
    rot = [[0, 0, 0, 0], [2, 120, 0, 0]]  # [t, yaw, tilt, roll]: a third of a turn in 2 s
    table = {"path": {"position": [[0, 0, 1.5, 4]], "rotation": rot}}
    section = parse_view_section(table, W, skeleton)
    quat_path = section.camera_path()
    matrix_path = section.camera_path("matrix")  # what --rotation-interp matrix asks for
    assert quat_path is not None and matrix_path is not None
    dets_q, dets_m = [], []
    for t in np.linspace(0.0, 2.0, 9):
        dets_q.append(np.linalg.det(quat_path.camera(t).rotation()))
        dets_m.append(np.linalg.det(matrix_path.camera(t).rotation()))
    np.testing.assert_allclose(dets_q, 1.0, atol=1e-12)
    assert dets_m[0] == pytest.approx(1.0) and dets_m[-1] == pytest.approx(1.0)
    assert min(dets_m) == pytest.approx(0.25, abs=0.01)  # mid-way: (1 + cos 120°)² / 1 = ¼
    mid_q, mid_m = quat_path.camera(1.0), matrix_path.camera(1.0)
    np.testing.assert_allclose(mid_q.forward, Camera(yaw=np.radians(60.0)).forward, atol=1e-12)
    # the matrix shrank the plane of the turn by half, not the vertical: the picture is
    # squashed, a point above the centre of view lands half as far up
    p = mid_q.position + mid_q.forward + 0.2 * mid_q.up + 0.1 * mid_q.right
    px_q, px_m = mid_q.project(p[None], 200, 200)[0], mid_m.project(p[None], 200, 200)[0]
    assert px_m[0] == pytest.approx(px_q[0])
    assert 100 - px_m[1] == pytest.approx(0.5 * (100 - px_q[1]))
    rolled = {"path": {"position": [[0, 0, 1.5, 4]], "rotation": rot, "rotation_interp": "matrix"}}
    cfg = parse_view_section(rolled, W, skeleton).camera_path()
    assert cfg is not None and cfg.rotation_interp == "matrix"


def test_the_circle_of_confusion_grows_away_from_the_focal_plane() -> None:
    cam = Camera(fov_y=45.0, focus_distance=3.0, aperture=0.05)
    d = np.array([1.0, 2.0, 3.0, 6.0, 100.0])
    c = circle_of_confusion(cam, d, 480)
    assert c[2] == 0.0
    assert c[1] < c[0] and c[3] < c[4]
    f_px = 240 / np.tan(np.radians(22.5))
    assert c[3] == pytest.approx(0.05 * (1 / 3 - 1 / 6) * f_px)  # the thin-lens disc
    cam.aperture = 0.0
    assert np.all(circle_of_confusion(cam, d, 480) == 0.0)


def test_the_dof_section_gives_the_path_its_aperture(skeleton: Skeleton) -> None:
    table = {"dof": {"aperture": 0.03, "max_blur_px": 10}, "path": {"position": KEYS}}
    section = parse_view_section(table, W, skeleton)
    path = section.camera_path()
    assert path is not None and path.camera(1.0).aperture == 0.03
    assert section.dof.max_blur_px == 10
    with pytest.raises(ConfigError, match=r"view\.dof\.aperture"):
        parse_view_section({"dof": {"aperture": -0.1}}, W, skeleton)
