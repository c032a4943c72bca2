"""One window test: the glfw viewer under Xvfb, fed from a mailbox while a loop runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.sink import Event, Mailbox, SinkContext, Tick

pytestmark = [pytest.mark.gl, pytest.mark.slow]


@pytest.fixture
def xvfb_display() -> Iterator[str]:
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    # -displayfd: Xvfb picks a free display number and writes it to us.
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(write_fd,),
    )  # fmt: skip
    os.close(write_fd)
    with os.fdopen(read_fd) as pipe:
        number = pipe.readline().strip()
    if proc.poll() is not None or not number:
        pytest.skip("Xvfb failed to start")
    display = f":{number}"
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = display  # the spawned viewer inherits it
    try:
        yield display
    finally:
        if old is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = old
        proc.terminate()
        proc.wait(5)


def test_window_draws_frames_from_the_mailbox(xvfb_display: str, skeleton: Skeleton) -> None:
    from puppet.view.app import run_window

    mailbox = Mailbox()
    pose = Pose(skeleton)
    fk = ForwardKinematics(skeleton)
    stop_feeding = threading.Event()

    def loop() -> None:  # stands in for the daemon's loop thread
        i = 0
        while not stop_feeding.is_set():
            pose.q[skeleton.dof_index["elbow_l"]] = -1.0 - 0.5 * np.sin(i / 50)
            fk.compute(pose)
            events = (Event("record_start", 0.0, {"take": "t1"}),) if i == 3 else ()
            tick = Tick(i, i / 250, pose.q, pose.world, np.zeros(0), np.zeros(0),
                        np.zeros(0, bool), (), events)  # fmt: skip
            mailbox.put(tick)
            i += 1
            time.sleep(0.004)

    feeder = threading.Thread(target=loop, daemon=True)
    feeder.start()
    ctx = SinkContext(skeleton, lambda: (), (), None, lambda cb: None)
    stop = threading.Event()
    try:
        result = run_window(mailbox, ctx, stop, max_frames=40)
    finally:
        stop_feeding.set()
        feeder.join(2)
    if not result:
        pytest.fail("the viewer process returned no frame statistics")
    assert result["frames"] == 40
    assert result["render_ms_p50"] > 0
    assert not stop.is_set()  # reaching max_frames is not the user closing the window
