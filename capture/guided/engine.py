"""The capture engine: the only code that drives the arm and the camera.

For each planned pose: move (with a deadline), wait until settled, grab a frame that started after
the settle moment, read the pose again (reject the frame if the arm moved meanwhile), detect, and
store the frame with its pose. A failed pose is recorded as a ``skip`` with its reason. A protective
stop pauses the run and asks the user whether to recover; Ctrl-C stops the arm and closes the
session cleanly, so ``--resume`` can continue it without losing or duplicating a frame (the
records carry the plan index of every pose already done).

Arm and camera faults are told apart by which device raised, and handled separately:

- camera (a grab fails, the device is gone): the camera is closed and reopened with backoff
  (``retry_backoff_s`` doubling up to ``retry_backoff_max_s``, :mod:`capture.guided.retry`) for
  up to ``camera_retry_budget_s``; the arm is not moved meanwhile, nor until the camera is
  back; then the same pose is settled and grabbed again (the arm is still there);
- arm link (LinkLostError from the arm; the adapter has stopped the arm as well as it could):
  the arm is reconnected with the same backoff for up to ``arm_retry_budget_s``, stopped again,
  and the pose is tried again (``pose_attempts`` in all, then skipped).

The budgets are the cell config's ``robot.recovery`` (:class:`CaptureSettings.recovery`). When a
budget runs out the session closes (SessionAborted, exit 1) and stays resumable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from armcal.capture.guided.planner import Plan, PlannedPose
from armcal.capture.guided.retry import RetryPolicy
from armcal.capture.store.cell_config import RecoverySettings
from armcal.capture.store.records import FrameRecord
from armcal.capture.store.session import SessionWriter
from armcal.core.errors import (
    ArmcalError,
    DeviceError,
    LinkLostError,
    ProtectiveStopError,
    SafetyError,
)
from armcal.core.transforms import rotation_angle_between, ur_pose_of
from armcal.drivers.protocols import Arm, Camera
from armcal.drivers.settings import SettleSettings
from armcal.solver import Detection


class CaptureUI(Protocol):
    """How the engine talks to the person at the cell."""

    def confirm(self, question: str) -> bool:
        """Ask a yes/no question; False unless the user says yes."""

    def pose_status(self, done: int, total: int, message: str) -> None:
        """Report the outcome of one pose (``done`` of ``total``)."""


@dataclass(frozen=True)
class CaptureSettings:
    """Motion, timing and fault budgets of a capture run.

    Attributes:
        kind: move kind, ``"joint"`` or ``"linear"``.
        speed, acceleration: of every move, in the kind's units (rad/s, rad/s^2 or m/s, m/s^2).
        move_deadline_s: deadline of one move, s.
        settle: when the arm counts as settled before a grab (the cell config's
            ``robot.settle``).
        grab_timeout_s: time allowed for a frame newer than the settle moment, s.
        max_motion_during_grab_m, max_rotation_during_grab_deg: a frame is rejected when the
            arm moved more than this (m, deg) between the settle and the read after the grab.
        max_retries_after_recovery: protective stops recovered at one pose before giving up.
        recovery: fault budgets and backoff (the cell config's ``robot.recovery``).
    """

    kind: str = "joint"
    speed: float = 0.25
    acceleration: float = 0.5
    move_deadline_s: float = 30.0
    settle: SettleSettings = field(default_factory=SettleSettings)
    grab_timeout_s: float = 3.0
    max_motion_during_grab_m: float = 2e-4
    max_rotation_during_grab_deg: float = 0.02
    max_retries_after_recovery: int = 1
    recovery: RecoverySettings = field(default_factory=RecoverySettings)


@dataclass
class CaptureOutcome:
    """What a run did: frames stored, poses skipped (plan index, reason), how it ended:
    ``ended`` "completed" (every planned pose done) or "stopped early" (the stop rule ended it:
    ``stop_message`` says why, e.g. the uncertainty target met or the frame budget spent)."""

    frames: list[FrameRecord] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)
    ended: str = "completed"
    stop_message: str = ""


class SessionAborted(DeviceError):
    """The run ended before its plan: the session is closed and resumable."""


class CameraFault(Exception):
    """Internal: the camera (not the arm) failed; ``cause`` is its DeviceError."""

    def __init__(self, cause: DeviceError):
        super().__init__(str(cause))
        self.cause = cause


class PlanDeclined(ArmcalError):
    """The user did not confirm a plan; nothing moved for it."""

    exit_code = 1


DetectFn = Callable[[np.ndarray], Detection]
StopRule = Callable[[list[FrameRecord]], "str | None"]
ChooseNext = Callable[[list[PlannedPose], list[FrameRecord]], int]


def done_plan_indices(writer: SessionWriter) -> set[int]:
    """Plan indices that already have a frame or a skip record (for ``--resume``)."""
    done = {f.plan_index for f in writer.session.frames if f.plan_index is not None}
    done |= {s.plan_index for s in writer.session.skips if s.plan_index is not None}
    return done


class CaptureEngine:
    """Runs a :class:`Plan` on an :class:`Arm` and a :class:`Camera`, storing into a session."""

    def __init__(self, arm: Arm, camera: Camera, writer: SessionWriter, detect: DetectFn,
                 ui: CaptureUI, settings: CaptureSettings | None = None):
        self.arm = arm
        self.camera = camera
        self.writer = writer
        self.detect = detect
        self.ui = ui
        self.settings = settings or CaptureSettings()
        self.detections: dict[str, Detection] = {}
        self._camera_down_since: float | None = None
        self._arm_down_since: float | None = None

    def run(self, plan: Plan, *, stop_rule: StopRule | None = None,
            choose_next: ChooseNext | None = None) -> CaptureOutcome:
        """Execute the plan's poses not done yet. Raises SessionAborted when stopped early."""
        outcome = CaptureOutcome()
        done = done_plan_indices(self.writer)
        remaining = [p for p in plan.poses if p.index not in done]
        total = len(plan.poses)
        self.writer.mark("open", f"capture run, {len(remaining)} of {total} poses to go")
        try:
            while remaining:
                if stop_rule is not None:
                    reason = stop_rule(self.writer.frames)
                    if reason:
                        outcome.ended, outcome.stop_message = "stopped early", reason
                        break
                k = choose_next(remaining, self.writer.frames) if choose_next else 0
                pose = remaining.pop(k)
                self._do_pose(pose, outcome, total - len(remaining), total)
        except KeyboardInterrupt as exc:
            self._stop_arm()
            cause = exc.args[0] if exc.args and exc.args[0] else "Ctrl-C"  # or SIGTERM, SIGHUP
            self.writer.mark("close", f"interrupted by the user ({cause})")
            raise
        except SessionAborted as exc:
            self._stop_arm()
            self.writer.mark("close", str(exc))
            raise
        self.writer.mark("close", outcome.ended)
        return outcome

    def _stop_arm(self) -> None:
        try:
            self.arm.stop()
        except DeviceError:
            pass  # the link may be what failed; the arm's own deadline stops it

    def _do_pose(self, pose: PlannedPose, outcome: CaptureOutcome, done: int, total: int) -> None:
        retries = link_losses = 0
        at_pose = False  # the arm reached this pose and has not moved since
        while True:
            try:
                if not at_pose:
                    self._move(pose)
                    at_pose = True
                frame, message = self._capture_here(pose)
            except CameraFault as fault:
                self._recover_camera(pose, fault.cause, done, total)
                continue  # the arm is still at the pose: settle and grab again
            except ProtectiveStopError as exc:
                at_pose = False
                question = (f"Protective stop at pose {pose.index + 1} of {total}: {exc}. The arm "
                            "is stopped. Unlock the protective stop and continue?")
                if retries >= self.settings.max_retries_after_recovery or not self.ui.confirm(
                        question):
                    self._skip(pose, f"protective stop: {exc}", outcome, done, total)
                    raise SessionAborted(f"stopped after a protective stop at pose "
                                         f"{pose.index + 1}: {exc}") from None
                self.arm.recover_protective_stop()
                retries += 1
                continue
            except LinkLostError as exc:
                at_pose = False
                link_losses += 1
                # when this aborts, the pose has no record: --resume tries it again
                self._recover_arm(pose, exc, done, total)
                if link_losses >= self.settings.recovery.pose_attempts:
                    self._skip(pose, f"link lost {link_losses} times at this pose: {exc}",
                               outcome, done, total)
                    return
                continue
            except SafetyError as exc:
                self._skip(pose, f"refused: {exc}", outcome, done, total)
                return
            except DeviceError as exc:
                self._skip(pose, str(exc), outcome, done, total)
                return
            break
        if frame is None:
            self._skip(pose, message, outcome, done, total)
            return
        outcome.frames.append(frame)
        self.ui.pose_status(done, total, message)

    # -- device faults -----------------------------------------------------------------------
    def _retry_policy(self, budget_s: float) -> RetryPolicy:
        r = self.settings.recovery
        return RetryPolicy(budget_s, r.retry_backoff_s, r.retry_backoff_max_s)

    def _recover_camera(self, pose: PlannedPose, cause: DeviceError, done: int,
                        total: int) -> None:
        """Reopen the camera with backoff until it works or the budget is spent; the arm is not
        moved meanwhile. Raises SessionAborted when the camera does not come back."""
        budget_s = self.settings.recovery.camera_retry_budget_s
        self._camera_down_since = self._camera_down_since or time.monotonic()
        self.ui.pose_status(done, total, f"camera lost at pose {pose.index + 1} ({cause}); "
                            "reopening it, the arm stays where it is")

        def reopen() -> None:
            try:
                self.camera.close()
            except ArmcalError:
                pass  # the device is gone: nothing to release
            self.camera.open()

        out = self._retry_policy(budget_s).retry(reopen, self._camera_down_since, cause)
        if not out.recovered:
            raise SessionAborted(
                f"camera lost at pose {pose.index + 1} and not back after {out.attempts} reopen "
                f"attempts in {out.waited_s:.1f} s (budget {budget_s:g} s): {out.last_error}; "
                "the arm was not moved meanwhile")
        self.ui.pose_status(done, total, f"camera back {out.waited_s:.1f} s after the fault "
                            f"was seen ({out.attempts} reopen attempt"
                            f"{'s' * (out.attempts > 1)})")

    def _recover_arm(self, pose: PlannedPose, cause: LinkLostError, done: int,
                     total: int) -> None:
        """Reconnect the arm with backoff until it answers or the budget is spent, then stop it
        (whatever it was doing). Raises SessionAborted when it does not come back."""
        budget_s = self.settings.recovery.arm_retry_budget_s
        self._arm_down_since = self._arm_down_since or time.monotonic()
        self.ui.pose_status(done, total, f"link to the arm lost at pose {pose.index + 1}: "
                            f"{cause}; reconnecting")

        def reconnect() -> None:
            self.arm.connect()
            self.arm.stop()

        try:
            out = self._retry_policy(budget_s).retry(reconnect, self._arm_down_since, cause,
                                                     give_up_on=(SafetyError,))
        except SafetyError as exc:  # reachable but blocked: a person must act
            raise SessionAborted(f"link to the arm lost at pose {pose.index + 1}; the arm "
                                 f"answers again but: {exc}") from None
        if not out.recovered:
            raise SessionAborted(
                f"link to the arm lost at pose {pose.index + 1} and not back after "
                f"{out.attempts} reconnect attempts in {out.waited_s:.1f} s (budget "
                f"{budget_s:g} s): {out.last_error}")
        self.ui.pose_status(done, total, f"reconnected to the arm after {out.waited_s:.1f} s "
                            f"({out.attempts} attempt{'s' * (out.attempts > 1)})")

    def _skip(self, pose: PlannedPose, reason: str, outcome: CaptureOutcome, done: int,
              total: int) -> None:
        self.writer.add_skip(pose.index, reason)
        outcome.skipped.append((pose.index, reason))
        self.ui.pose_status(done, total, f"pose {pose.index + 1} skipped: {reason}")

    def _move(self, pose: PlannedPose) -> None:
        """Move to the pose (only while the camera is up: it is, or it was recovered)."""
        s = self.settings
        self.arm.move_to(pose.T_base_tcp, speed=s.speed, acceleration=s.acceleration,
                         deadline_s=s.move_deadline_s, kind=s.kind)
        self._arm_down_since = None

    def _grab(self, t: float):
        try:
            frame = self.camera.grab_after(t, timeout_s=self.settings.grab_timeout_s)
        except DeviceError as exc:
            raise CameraFault(exc) from None
        self._camera_down_since = None
        return frame

    def _capture_here(self, pose: PlannedPose) -> tuple[FrameRecord | None, str]:
        """Settle, grab, check and store at the pose the arm is at (it does not move here)."""
        s = self.settings
        settled = self.arm.wait_settled(dwell_s=s.settle.dwell_s, timeout_s=s.settle.timeout_s,
                                        speed_tol=s.settle.speed_tol)
        frame = self._grab(settled.timestamp)
        after = self.arm.read_pose()
        moved_m = float(np.linalg.norm(after.T_base_tcp[:3, 3] - settled.T_base_tcp[:3, 3]))
        turned_deg = float(np.degrees(rotation_angle_between(after.T_base_tcp,
                                                             settled.T_base_tcp)))
        if moved_m > s.max_motion_during_grab_m or turned_deg > s.max_rotation_during_grab_deg:
            return None, (f"arm moved during the grab ({moved_m * 1000:.2f} mm, "
                          f"{turned_deg:.3f} deg); frame rejected")
        if frame.timestamp <= settled.timestamp:
            return None, "camera returned a frame older than the settle moment; frame rejected"
        detection = self.detect(frame.image)
        record = self.writer.add_frame(
            frame.image, settled.T_base_tcp, joints=settled.joints,
            tcp_offset=settled.tcp_offset, robot_time=settled.timestamp,
            camera_time=frame.timestamp, plan_index=pose.index,
            source=f"capture: plan pose {pose.index}, UR p"
                   f"{np.round(ur_pose_of(settled.T_base_tcp), 5).tolist()}")
        self.detections[record.id] = detection
        found = (f"board found, {len(detection.ids)} corners" if detection.found
                 else f"board not found ({detection.reason})")
        return record, f"pose {pose.index + 1}: stored {record.id}, {found}"
