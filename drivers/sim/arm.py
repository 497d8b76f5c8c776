"""A simulated UR arm implementing :class:`drivers.protocols.Arm`, physically.

Motion: every move follows a straight path (TCP position linear, rotation slerp) driven by a
trapezoidal speed profile (:mod:`drivers.sim.motion`): ``speed``/``acceleration`` are m/s, m/s^2
for linear moves and rad/s, rad/s^2 of the leading joint for joint moves.
The commanded speed is scaled by the pendant's speed slider (``speed_slider``). Stops (``stop()``, a
protective stop, an expired deadline) decelerate along the same path at ``BRAKE_FACTOR`` times the
commanded acceleration. The true TCP pose is a function of time kept as a history of segments, so
:meth:`SimArm.true_pose_at` answers for past moments too (the camera renders old frames with it).

Clock: the sim's clock is the real ``time.monotonic()``; every timestamp it reports is on that
clock. ``time_scale`` (wall seconds per simulated second, 1.0 = real time, 0.1 = ten times faster)
only shortens what the sim spends: move durations and the settle dwell are multiplied by it. Caller
deadlines and timeouts (``deadline_s``, ``timeout_s``) are wall seconds and are not scaled. Reported
TCP speeds are simulated (physical) speeds, in the units of the commanded ones.

"IK" is a reachability model (:mod:`drivers.sim.reach`): the flange must stay in a spherical
shell ``reach_min .. reach_max`` around the shoulder point, along the whole path. Joint angles
are a placeholder: a smooth function of the flange pose, not UR inverse kinematics.

Absolute error (``kinematic_error_mm`` > 0): the path above is what the controller believes and
reports (plus ``noise_*``, its repeatability); the tool is physically at
``T_base_tcp @ E(T_base_tcp)``, the error of a perturbed UR5e (:mod:`drivers.sim.kinematic_error`).
:meth:`SimArm.true_pose_at` gives that physical pose, which the camera renders.

Faults: :meth:`SimArm.inject_protective_stop` (mid-move: the arm brakes, the move raises
ProtectiveStopError, the state shows it until :meth:`SimArm.recover_protective_stop`),
:meth:`SimArm.drop_link` / :meth:`SimArm.restore_link` (every call raises LinkLostError; a move in
progress raises after ``link_timeout_s`` or at its deadline, whichever is first, and the controller
finishes that motion on its own since nothing can reach it to stop it).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.core.errors import DeviceError, LinkLostError, ProtectiveStopError, SafetyError
from armcal.core.transforms import T_from_ur_pose, check_rigid, make_T
from armcal.drivers.protocols import ArmSample, ArmState, MoveKind
from armcal.drivers.safety import HardLimits, check_motion, check_state, check_target
from armcal.drivers.settings import MotionLimits
from armcal.drivers.sim.kinematic_error import KinematicErrorField
from armcal.drivers.sim.motion import Segment, path_length, trapezoid
from armcal.drivers.sim.reach import ReachShell
from armcal.drivers.sim.settings import SimArmSettings

#: Stops decelerate at this multiple of the commanded acceleration.
BRAKE_FACTOR = 3.0
#: Polling period of blocking calls, wall seconds.
TICK_S = 0.004
#: Segments of true-pose history kept (older ones are forgotten).
HISTORY = 10000
#: The simulated arm is a UR behind ur_rtde: it refuses the speeds and accelerations ur_rtde
#: refuses (m/s, m/s^2, rad/s, rad/s^2). They are drivers.ur.settings.UR_RTDE_HARD_LIMITS'
#: values (tests/drivers/test_sim_arm.py checks it) without the sim importing the UR driver.
SIM_HARD_LIMITS = HardLimits(max_speed=3.0, max_acceleration=150.0, max_joint_speed=3.14,
                             max_joint_acceleration=40.0)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in np.asarray(v).reshape(-1)) + "]"


class SimArm:
    """Simulated arm (see the module docstring). Thread-safe: ``stop()`` may come from another
    thread while ``move_to`` blocks.

    Test and demo hooks besides the :class:`~drivers.protocols.Arm` protocol:
    :meth:`true_pose_at`, :meth:`inject_protective_stop`, :meth:`drop_link`,
    :meth:`restore_link`, :meth:`guide_by_hand`.
    """

    def __init__(self, settings: SimArmSettings, rng: np.random.Generator | None = None):
        self.settings = settings
        self.limits: MotionLimits = settings.limits
        self._rng = np.random.default_rng() if rng is None else rng
        self._lock = threading.RLock()
        self._T_flange_tcp = T_from_ur_pose(settings.tcp_offset)
        self._reach = ReachShell(settings, self._T_flange_tcp)
        self._rest = settings.start_pose.copy()
        self._kinematics = None
        if settings.kinematic_error_mm > 0:
            self._kinematics = KinematicErrorField(settings.kinematic_error_mm,
                                                   settings.kinematic_seed, self._T_flange_tcp,
                                                   self._rest)
        self._segments: list[Segment] = []
        self._connected = False
        self._link_up = True
        self._link_lost_at = 0.0
        self._protective = settings.fault == "protective_stop"
        self._estop = settings.fault == "emergency_stop"
        self._program = settings.fault not in ("protective_stop", "program_stopped",
                                               "emergency_stop")
        self._freedrive = False
        self._moving = False
        self._stop_requested = False
        self._pending_stop_at: float | None = None

    # ---- truth ---------------------------------------------------------------------------
    def true_pose_at(self, t: float) -> np.ndarray:
        """(4, 4) true (physical) ``T_base_tcp`` at monotonic time ``t`` (past, present or
        planned): the controller's pose with the arm's absolute error applied."""
        with self._lock:
            T = self._path_pose_at(t)
            return T if self._kinematics is None else T @ self._kinematics.error(T)

    def _path_pose_at(self, t: float) -> np.ndarray:
        """(4, 4) ``T_base_tcp`` as the controller believes it (the commanded path)."""
        with self._lock:
            self._apply_faults(time.monotonic())
            for seg in reversed(self._segments):
                if seg.t0 <= t:
                    return seg.pose(t)
            return self._rest.copy()

    def _true_twist(self, t: float) -> np.ndarray:
        for seg in reversed(self._segments):
            if seg.t0 <= t:
                return seg.twist(t)
        return np.zeros(6)

    def _physically_moving(self, now: float) -> bool:
        return bool(self._segments) and now < self._segments[-1].t_end

    # ---- faults --------------------------------------------------------------------------
    def inject_protective_stop(self, after_s: float = 0.0) -> None:
        """Trigger a protective stop ``after_s`` wall seconds from now (mid-move: it brakes)."""
        with self._lock:
            self._pending_stop_at = time.monotonic() + max(float(after_s), 0.0)

    def _apply_faults(self, now: float) -> None:
        at = self._pending_stop_at
        if at is None or now < at:
            return
        self._pending_stop_at = None
        self._brake(at)
        self._protective = True
        self._program = False

    def _brake(self, t_stop: float) -> None:
        if self._segments:
            seg = self._segments[-1]
            self._segments[-1] = seg.braked(t_stop, BRAKE_FACTOR * seg.acceleration)

    def drop_link(self) -> None:
        """Cut the link: every later call raises LinkLostError until :meth:`restore_link`."""
        with self._lock:
            if self._link_up:
                self._link_up = False
                self._link_lost_at = time.monotonic()

    def restore_link(self) -> None:
        """Bring the link back (the adapter has reconnected)."""
        with self._lock:
            self._link_up = True

    def _require_link(self) -> None:
        if not self._connected:
            raise DeviceError("sim arm: not connected (call connect() first)")
        if not self._link_up:
            raise LinkLostError("sim arm: the link to the controller is lost")

    # ---- Arm protocol --------------------------------------------------------------------
    def connect(self) -> None:
        """Connect; DeviceError when the sim is configured ``fault: unreachable`` or the link is
        dropped."""
        with self._lock:
            if self.settings.fault == "unreachable" or not self._link_up:
                raise DeviceError("sim arm: controller not reachable (simulated fault)")
            self._connected = True

    def close(self) -> None:
        """Stop any motion (when reachable) and disconnect. Safe to call twice."""
        with self._lock:
            if self._connected and self._link_up:
                self.stop()
            self._connected = False

    def state(self) -> ArmState:
        """Mode and safety state; ``connected=False`` when not connected or the link is lost."""
        with self._lock:
            self._apply_faults(time.monotonic())
            if not (self._connected and self._link_up):
                return ArmState(False, 0, 1, False, False, False)
            safety = 7 if self._estop else 3 if self._protective else 1
            return ArmState(connected=True, robot_mode=3 if self._estop else 7,
                            safety_mode=safety, protective_stopped=self._protective,
                            emergency_stopped=self._estop, program_running=self._program,
                            remote_control=True, speed_fraction=self.settings.speed_slider)

    def read_pose(self) -> ArmSample:
        """Reported pose: the controller's pose now plus the configured noise (repeatability),
        with joints and offset (the physical pose differs by the absolute error)."""
        with self._lock:
            self._require_link()
            now = time.monotonic()
            T = self._path_pose_at(now)
            s = self.settings
            if s.noise_translation_m > 0 or s.noise_rotation_rad > 0:
                dR = Rotation.from_rotvec(self._rng.normal(0, s.noise_rotation_rad, 3)).as_matrix()
                T = make_T(dR @ T[:3, :3], T[:3, 3] + self._rng.normal(0, s.noise_translation_m, 3))
            return ArmSample(T_base_tcp=T, joints=self._reach.joints(T),
                             tcp_offset=np.array(s.tcp_offset), timestamp=now,
                             tcp_speed=self._true_twist(now))

    def check_reachable(self, T_base_tcp: np.ndarray) -> str | None:
        """None when ``T_base_tcp`` is inside the workspace box and the reach shell, else why."""
        try:
            check_target(T_base_tcp, self.limits)
            T = np.asarray(T_base_tcp, dtype=float)
            self._reach.check_path(T, T)
        except SafetyError as exc:
            return str(exc)
        return None

    def _refuse_unless_ready(self) -> None:
        """The state checks every arm applies (:mod:`drivers.safety`), plus freedrive and busy."""
        check_state(self.state())
        if self._freedrive:
            raise SafetyError("refused move: the arm is in freedrive")
        if self._moving:
            raise SafetyError("refused move: another motion is in progress")

    def move_to(self, T_base_tcp: np.ndarray, *, speed: float, acceleration: float,
                deadline_s: float, kind: MoveKind = "joint") -> ArmSample:
        """Move to ``T_base_tcp`` (4, 4) at ``speed``/``acceleration`` (m/s, m/s^2 for linear;
        rad/s, rad/s^2 for joint) and block until there; see :class:`~drivers.protocols.Arm`."""
        t_call = time.monotonic()
        with self._lock:
            self._require_link()
            self._refuse_unless_ready()
            check_motion(speed, acceleration, kind, self.limits, SIM_HARD_LIMITS)
            check_target(T_base_tcp, self.limits)
            T_to = np.array(T_base_tcp, dtype=float)
            if not (math.isfinite(deadline_s) and deadline_s > 0):
                raise SafetyError(f"refused move: deadline_s must be positive, got {deadline_s!r}")
            now = time.monotonic()
            T_from = self._path_pose_at(now)
            self._reach.check_path(T_from, T_to)
            length = path_length(T_from, T_to, kind)
            phases, duration = trapezoid(length, speed * self.settings.speed_slider, acceleration)
            self._segments.append(Segment(now, self.settings.time_scale, T_from, T_to, length,
                                           phases, duration, float(acceleration)))
            del self._segments[:-HISTORY]
            self._moving = True
            self._stop_requested = False
        try:
            return self._follow(t_call, float(deadline_s))
        finally:
            with self._lock:
                self._moving = False
                self._stop_requested = False

    def _follow(self, t_call: float, deadline_s: float) -> ArmSample:
        while True:
            now = time.monotonic()
            with self._lock:
                self._apply_faults(now)
                seg = self._segments[-1]
                error = None
                if not self._link_up:
                    waited = now - max(self._link_lost_at, t_call)
                    if waited >= self.settings.link_timeout_s or now - t_call >= deadline_s:
                        raise LinkLostError(f"sim arm: link lost during the move (no status for "
                                            f"{waited:.2f} s)")
                elif self._protective:
                    error = ProtectiveStopError(f"sim arm: protective stop during the move; "
                                                f"the arm stopped at {_fmt(seg.T_to[:3, 3])} m")
                elif self._stop_requested:
                    self._brake(now)
                    error = SafetyError("sim arm: the move was stopped before reaching the target")
                elif now >= seg.t_end:
                    return self.read_pose()
                elif now - t_call >= deadline_s:
                    self._brake(now)
                    error = LinkLostError(f"sim arm: the move did not finish within its deadline "
                                          f"of {deadline_s:g} s; the arm was stopped")
                if error is not None:
                    t_halt = self._segments[-1].t_end
                    break
            time.sleep(min(TICK_S, max(seg.t_end - now, 0.0)) or TICK_S / 4)
        time.sleep(max(t_halt - time.monotonic(), 0.0))
        raise error

    def wait_settled(self, *, dwell_s: float, timeout_s: float,
                     speed_tol: float = 1e-3) -> ArmSample:
        """Wait until TCP linear (m/s) and angular (rad/s) speeds stay below ``speed_tol`` for
        ``dwell_s * time_scale`` wall seconds; DeviceError after ``timeout_s`` wall seconds."""
        t_start = time.monotonic()
        quiet_since: float | None = None
        dwell = max(float(dwell_s), 0.0) * self.settings.time_scale
        while True:
            now = time.monotonic()
            with self._lock:
                self._require_link()
                twist = self._true_twist(now)
                still = max(np.linalg.norm(twist[:3]), np.linalg.norm(twist[3:])) < speed_tol
                quiet_since = (quiet_since or now) if still else None
                if quiet_since is not None and now - quiet_since >= dwell:
                    return self.read_pose()
            if now - t_start >= timeout_s:
                raise DeviceError(f"sim arm: the arm did not settle within {timeout_s:g} s")
            time.sleep(TICK_S)

    def stop(self) -> None:
        """Brake any motion now (a blocking ``move_to`` in another thread then raises).
        Never raises for an idle arm; LinkLostError if the link is down while it still moves."""
        with self._lock:
            now = time.monotonic()
            if self._moving:
                self._stop_requested = True
            elif self._physically_moving(now):
                self._require_link()
                self._brake(now)

    def set_freedrive(self, enabled: bool) -> None:
        """Enter (refused while moving or not ready) or leave freedrive."""
        with self._lock:
            self._require_link()
            if enabled:
                self._refuse_unless_ready()
            self._freedrive = bool(enabled)

    def guide_by_hand(self, T_base_tcp: np.ndarray, duration_s: float) -> None:
        """Demo/test hook: in freedrive, the user pushes the TCP to ``T_base_tcp`` over
        ``duration_s`` wall seconds at constant speed. Returns at once."""
        with self._lock:
            self._require_link()
            if not self._freedrive:
                raise SafetyError("sim arm: the arm can be guided by hand only in freedrive")
            now = time.monotonic()
            T_from = self._path_pose_at(now)
            T_to = check_rigid(T_base_tcp, "sim arm hand-guided target")
            length = path_length(T_from, T_to, "linear")
            d = max(float(duration_s), 1e-3)
            self._segments.append(Segment(now, 1.0, T_from, T_to, length,
                                           ((0.0, 0.0, length / d, 0.0),), d))

    def recover_protective_stop(self) -> None:
        """Unlock a protective stop and restart the control program (no-op when not stopped).
        SafetyError while the emergency stop is engaged."""
        with self._lock:
            self._require_link()
            self._apply_faults(time.monotonic())
            if self._estop:
                raise SafetyError("sim arm: cannot recover: the emergency stop is engaged "
                                  "(release it on the pendant)")
            self._protective = False
            self._program = True
