"""One V4L2 adapter scenario, run in a subprocess started with LD_PRELOAD=fake_v4l2.so.

Usage: ``python scenario.py NAME JSON_ARGS``; prints ``RESULT {json}`` as its last stdout line.
The fake's control files come from the environment (FAKE_V4L2_DEVICE, FAKE_V4L2_SCENE_FILE,
FAKE_V4L2_DROP_FILE, FAKE_V4L2_STALL_FILE); see fake_v4l2.c for the frame content layout.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from dataclasses import asdict

import cv2

from armcal.core.errors import DeviceError, LinkLostError
from armcal.drivers.v4l2.camera import V4L2Camera, V4L2Settings

DEVICE = os.environ["FAKE_V4L2_DEVICE"]


def decode(image) -> dict:
    """The words the fake encoded in a frame: scene, sequence, intact check, exposure."""
    height, width = image.shape[:2]
    cell = width // 32
    words = []
    for band in range(4):
        row = image[band * 16 + 8]
        bits = "".join("1" if row[int((b + 0.5) * cell)][0] > 127 else "0" for b in range(32))
        words.append(int(bits, 2))
    scene, seq, check, exposure = words
    return {"scene": scene, "seq": seq, "intact": check == scene ^ seq ^ 0xC0FFEE00,
            "exposure": exposure}


def set_scene(number: int) -> None:
    """Move the 'arm': the fake encodes this number in every frame captured from now on."""
    path = os.environ["FAKE_V4L2_SCENE_FILE"]
    with open(path + ".tmp", "w") as fh:
        fh.write(str(number))
    os.replace(path + ".tmp", path)


def touch(path: str) -> None:
    with open(path, "w"):
        pass


def settings_of(args: dict) -> V4L2Settings:
    return V4L2Settings.from_dict({"device": DEVICE, **args.get("settings", {})}, "scenario")


def scenario_open(args: dict) -> dict:
    """Open with the given settings; report read-back values and warnings, grab one frame."""
    cam = V4L2Camera(settings_of(args))
    try:
        report = cam.open()
    except DeviceError as err:
        return {"error": type(err).__name__, "message": str(err)}
    frame = cam.grab_after(time.monotonic(), timeout_s=2.0)
    cam.close()
    cam.close()
    return {"values": report.values, "warnings": list(report.warnings),
            "frame": decode(frame.image), "shape": list(frame.image.shape),
            "dtype": str(frame.image.dtype)}


def scenario_stale(args: dict) -> dict:
    """The arm moves while nobody reads: raw read() versus grab_after()."""
    idle_s = args["idle_s"]
    set_scene(1)
    cap = cv2.VideoCapture(DEVICE, cv2.CAP_V4L2)
    cap.read()
    time.sleep(idle_s)
    set_scene(2)
    t = time.monotonic()
    _, image = cap.read()
    raw = {"frame": decode(image), "age_s": t - cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0}
    cap.release()

    set_scene(1)
    cam = V4L2Camera(settings_of(args))
    report = cam.open()
    before = cam.grab_after(time.monotonic(), timeout_s=2.0)
    time.sleep(idle_s)
    set_scene(2)
    t = time.monotonic()
    after = cam.grab_after(t, timeout_s=2.0)
    cam.close()
    return {"raw": raw, "before": decode(before.image), "after": decode(after.image),
            "t": t, "after_ts": after.timestamp, "grab": asdict(cam.last_grab),
            "values": report.values, "warnings": list(report.warnings)}


def scenario_timestamps(args: dict) -> dict:
    """Back-to-back grabs, each asking for a frame later than the previous one, then one ahead."""
    cam = V4L2Camera(settings_of(args))
    cam.open()
    frames = []
    t = time.monotonic()
    for _ in range(args["count"]):
        frame = cam.grab_after(t, timeout_s=2.0)
        frames.append({"t": t, "ts": frame.timestamp, "returned": time.monotonic(),
                       "sequence": frame.sequence, **decode(frame.image)})
        t = frame.timestamp
    ahead = time.monotonic() + args["ahead_s"]
    frame = cam.grab_after(ahead, timeout_s=2.0)
    cam.close()
    return {"frames": frames, "ahead": {"t": ahead, "ts": frame.timestamp,
                                        "returned": time.monotonic()}}


def scenario_drop(args: dict) -> dict:
    """Unplug the device; replug it after back_after_s (or never)."""
    drop = os.environ["FAKE_V4L2_DROP_FILE"]
    cam = V4L2Camera(settings_of(args))
    cam.open()
    cam.grab_after(time.monotonic(), timeout_s=2.0)
    set_scene(3)
    touch(drop)
    if args["back_after_s"] is not None:
        threading.Timer(args["back_after_s"], os.unlink, [drop]).start()
    t = time.monotonic()
    try:
        frame = cam.grab_after(t, timeout_s=args["timeout_s"])
    except LinkLostError as err:
        return {"ok": False, "error": type(err).__name__, "message": str(err),
                "elapsed_s": time.monotonic() - t}
    result = {"ok": True, "t": t, "ts": frame.timestamp, "elapsed_s": time.monotonic() - t,
              "frame": decode(frame.image), "grab": asdict(cam.last_grab),
              "values": cam.report.values}
    again = cam.grab_after(time.monotonic(), timeout_s=2.0)
    result["again"] = {"frame": decode(again.image), "grab": asdict(cam.last_grab)}
    cam.close()
    return result


def scenario_stall(args: dict) -> dict:
    """The camera stops delivering without an error; the timeout must hold; then it resumes."""
    stall = os.environ["FAKE_V4L2_STALL_FILE"]
    cam = V4L2Camera(settings_of(args))
    cam.open()
    touch(stall)
    time.sleep(0.2)  # let the buffers already filled be the stale ones
    t = time.monotonic()
    try:
        cam.grab_after(t, timeout_s=args["timeout_s"])
        result = {"raised": None}
    except LinkLostError as err:
        result = {"raised": type(err).__name__, "message": str(err)}
    result["elapsed_s"] = time.monotonic() - t
    os.unlink(stall)
    t = time.monotonic()
    frame = cam.grab_after(t, timeout_s=2.0)
    result["resumed"] = {"t": t, "ts": frame.timestamp, "grab": asdict(cam.last_grab)}
    cam.close()
    return result


class StandInArm:
    """A hardware stand-in for the arm (the V4L2 side is under test): moves are instant and
    recorded; ``on_settle(n)`` runs at the n-th wait_settled, while the arm is at its pose."""

    def __init__(self, on_settle):
        import numpy as np

        from armcal.drivers.settings import MotionLimits

        self.np, self.on_settle = np, on_settle
        self.limits = MotionLimits([-1, -1, -1], [1, 1, 1])
        self.T = np.eye(4)
        self.moves: list[float] = []
        self.settles = 0

    def _sample(self):
        from armcal.drivers.protocols import ArmSample

        z = self.np.zeros(6)
        return ArmSample(self.T, z, z, time.monotonic(), z)

    def move_to(self, T, **_):
        self.moves.append(time.monotonic())
        self.T = T
        return self._sample()

    def wait_settled(self, *, dwell_s, **_):
        self.settles += 1
        self.on_settle(self.settles)
        time.sleep(dwell_s)
        return self._sample()

    def read_pose(self):
        return self._sample()

    def stop(self):
        pass


class RecordingCamera:
    """The real V4L2Camera, with the time and outcome of every open() noted."""

    def __init__(self, camera: V4L2Camera):
        self.camera, self.opens = camera, []

    def open(self):
        try:
            report = self.camera.open()
        except DeviceError:
            self.opens.append((time.monotonic(), False))
            raise
        self.opens.append((time.monotonic(), True))
        return report

    def grab_after(self, t, *, timeout_s):
        return self.camera.grab_after(t, timeout_s=timeout_s)

    def close(self):
        self.camera.close()


def scenario_capture_unplug(args: dict) -> dict:
    """The capture engine over this camera: unplugged for unplug_s at the 3rd pose."""
    from pathlib import Path

    import numpy as np

    from armcal.capture.guided.engine import CaptureEngine, CaptureSettings
    from armcal.capture.guided.planner import Plan, PlannedPose
    from armcal.capture.store.cell_config import RecoverySettings
    from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
    from armcal.drivers.settings import SettleSettings
    from armcal.solver.board import board_from_dict
    from armcal.solver.detection.types import Detection

    drop = os.environ["FAKE_V4L2_DROP_FILE"]
    marks = {}

    def unplug(n: int) -> None:
        if n == 3:
            marks["unplug"] = time.monotonic()
            touch(drop)

            def replug():
                os.unlink(drop)
                marks["replug"] = time.monotonic()

            threading.Timer(args["unplug_s"], replug).start()

    board = board_from_dict({"type": "checkerboard", "inner_corners": [9, 6],
                             "square_size": 0.025})
    out = Path(args["out"])
    writer = SessionWriter.create(out, SessionHeader(setup="eye-to-hand", board=board))
    poses = []
    for k in range(5):
        T = np.eye(4)
        T[:3, 3] = [0.4 + 0.02 * k, 0.0, 0.3]
        poses.append(PlannedPose(k, T))
    arm = StandInArm(unplug)
    camera = RecordingCamera(V4L2Camera(settings_of(args)))
    camera.open()
    settings = CaptureSettings(settle=SettleSettings(dwell_s=0.05), grab_timeout_s=2.0,
                               recovery=RecoverySettings(camera_retry_budget_s=20.0))
    messages = []

    class UI:
        def confirm(self, question):
            return False

        def pose_status(self, done, total, message):
            messages.append(message)

    engine = CaptureEngine(arm, camera, writer, lambda image: Detection(False, reason="stand-in"),
                           UI(), settings)
    t0 = time.monotonic()
    outcome = engine.run(Plan(tuple(poses), start_T_base_tcp=poses[0].T_base_tcp))
    elapsed = time.monotonic() - t0
    camera.close()
    session = load_session(out)
    return {"frames": [f.plan_index for f in session.frames],
            "camera_times": [f.camera_time for f in session.frames],
            "skipped": outcome.skipped, "ended": outcome.ended, "moves": arm.moves,
            "opens": camera.opens, "marks": marks, "messages": messages, "elapsed_s": elapsed,
            "closed_reason": session.closed_reason}


SCENARIOS = {"open": scenario_open, "stale": scenario_stale, "timestamps": scenario_timestamps,
             "drop": scenario_drop, "stall": scenario_stall,
             "capture_unplug": scenario_capture_unplug}

if __name__ == "__main__":
    name, arguments = sys.argv[1], json.loads(sys.argv[2])
    print("RESULT " + json.dumps(SCENARIOS[name](arguments)), flush=True)
