"""The calibration file (docs/design.md, "Calibration file"): one typed record, written by
``armcal solve`` and read back by ``validate``, ``report``, ``plan`` and ``capture``.

:class:`CalibrationFile` holds everything the file says. ``to_dict()`` writes the mapping (the
contract's keys plus the extra ones); :meth:`CalibrationFile.from_dict` reads exactly what
``to_dict`` writes back into the same record (tests/capture/store/test_calibration_file.py
round-trips both ways). Derived forms of a transform (translation, quaternion, rotation vector,
roll-pitch-yaw: :mod:`~armcal.capture.store.transform_forms`) are checked against its ``matrix``
on reading, so a hand edit of one of them is an error, not a silently ignored number. The frame
names, TCP offset and the transforms under those names are
:mod:`~armcal.capture.store.calibration_frames`'.

Nothing in the file depends on the clock: a re-solve with the same seed writes the same bytes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armcal.capture.store.calibration_frames import (
    OPTICAL_MEANING,
    RPY_CONVENTION,
    FrameNames,
    TcpOffsetRecord,
    camera_transforms,
    cell_of_session,
    easy_handeye_parameters,
    easy_handeye_transformation,
    tcp_offset_from_frames,
)
from armcal.capture.store.calibration_records import (
    AxisStdRecord,
    CrossValidationRecord,
    FrameNote,
    FramesRecord,
    PoseCorrection,
    ResidualsRecord,
    RobotErrorRecord,
    SolverRecord,
    SquarePriorRecord,
    UncertaintyRecord,
)
from armcal.capture.store.fields import Fields
from armcal.capture.store.transform_forms import (  # noqa: F401 - re-exported
    DERIVED_TOLERANCE,
    read_transform,
    transform_entry,
)
from armcal.capture.store.yaml_io import load_yaml, save_yaml
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.solver.camera_model import Intrinsics
from armcal.solver.handeye import HandEye
from armcal.solver.intrinsics import intrinsics_from_dict, intrinsics_to_dict
from armcal.solver.result import CalibrationResult
from armcal.solver.uncertainty import AxisStd, Uncertainty

FILE_FORMAT = "armcal-calibration"
FILE_VERSION = 1
INTRINSICS_SOURCES = {"session": "given with the session",
                      "estimated": "estimated from this session's detections (calibrateCamera)"}


def _easy_handeye(cal: CalibrationFile) -> dict:
    """easy_handeye's layout (``parameters`` + ``transformation``: its loader reads the block as
    a file) beside the old flat keys, for the transform to publish (tests/capture/export)."""
    published = cal.named_transforms()[0]
    kind = "eye_on_hand" if cal.setup is Setup.EYE_IN_HAND else "eye_on_base"
    params = easy_handeye_parameters(cal.setup, cal.frame_names, published, f"/armcal_{kind}/")
    flat_frame = "robot_effector_frame" if params["eye_on_hand"] else "robot_base_frame"
    return {"eye_on_hand": params["eye_on_hand"], flat_frame: published.parent,
            "tracking_base_frame": published.child,
            "transformation": easy_handeye_transformation(published.T, 9), "parameters": params}


def _robot_error(result: CalibrationResult, unc: Uncertainty | None) -> RobotErrorRecord | None:
    if result.robot_sigma_translation_m is None or result.robot_sigma_preset is None:
        return None
    floor = unc.floor if unc is not None and unc.floor is not None else (0.0, 0.0)
    d = np.asarray(result.corrections_theta, float).reshape(-1, 6)
    return RobotErrorRecord(
        result.options.robot_model, result.robot_sigma_preset.translation_m * 1e3,
        float(np.degrees(result.robot_sigma_preset.rotation_rad)), result.robot_sigma_estimated,
        result.robot_sigma_translation_m * 1e3, float(np.degrees(result.robot_sigma_rotation_rad)),
        floor[0] * 1e3, float(np.degrees(floor[1])),
        float(np.linalg.norm(d[:, :3], axis=1).max() * 1e3) if d.size else 0.0,
        float(np.degrees(np.linalg.norm(d[:, 3:], axis=1).max())) if d.size else 0.0)


def _square_prior(result: CalibrationResult) -> SquarePriorRecord | None:
    priors = result.priors
    if priors is None:
        return None
    tol = None if priors.square_size_sigma_m is None else \
        priors.square_size_sigma_m / priors.square_size_m
    return SquarePriorRecord(priors.square_size_m * 1e3, tol, result.hand_eye.square_size * 1e3)


def _intrinsics_change(given: Intrinsics, used: Intrinsics) -> dict:
    """How the solve moved given intrinsics (fx, fy relative; cx, cy in px)."""
    Kg, Ku = given.K, used.K
    return {"fx_percent": round((Ku[0, 0] / Kg[0, 0] - 1) * 100, 4),
            "fy_percent": round((Ku[1, 1] / Kg[1, 1] - 1) * 100, 4),
            "cx_px": round(float(Ku[0, 2] - Kg[0, 2]), 3),
            "cy_px": round(float(Ku[1, 2] - Kg[1, 2]), 3)}


def uncertainty_record(unc: Uncertainty) -> UncertaintyRecord:
    """The file's record of a solver :class:`~armcal.solver.uncertainty.Uncertainty`."""
    def axis(a: AxisStd):
        return AxisStdRecord(np.asarray(a.translation_std_mm), np.asarray(a.rotation_std_deg),
                             f"{a.frame} frame", np.asarray(a.matrix_std))
    boot = unc.method == "bootstrap"
    return UncertaintyRecord(unc.method, unc.measures,
                             {n: axis(a) for n, a in unc.transforms.items()},
                             float(unc.square_size_std_mm),
                             int(unc.n_resamples) if boot else None,
                             int(unc.n_failed) if boot else None, unc.seed if boot else None)


@dataclass(frozen=True)
class CalibrationFile:
    """Everything a calibration file says.

    Attributes:
        hand_eye: the two transforms, the square size (m, as solved) and the intrinsics used.
        square_size_fixed: the square size was held at the board's nominal size.
        intrinsics_source: where the intrinsics came from and whether they were refined.
        uncertainty: the primary error bars (bootstrap, else jacobian), or None.
        uncertainty_jacobian: the Jacobian's error bars beside a bootstrap, or None.
        residuals: in-sample reprojection error.
        frames: used / rejected / not detected frames and rejected corners.
        robot_pose_corrections: used frame id -> estimated correction of its reported pose.
        solver: convergence, costs, options, observability.
        cross_validation: held-out error of k-fold cross-validation, or None.
        inputs: what the solve was computed from (session id and content hash, seed,
            detector settings, software versions, the nominal square size).
        robot_error: the arm's pose error level used (robust cost), or None.
        square_prior: the square size's nominal value, tolerance and solution, or None.
        intrinsics_given: the intrinsics the session came with, when the solve refined them.
        warnings: the solve's findings, one line each (docs/method.md, "Findings").
        path: the file it was read from (None for a record built in memory).
        frame_names: the cell's ROS frame names and the camera's link-to-optical convention.
        tcp_offset: the TCP on the flange the poses were reported with (None: not recorded).
        cell: what identifies the cell (robot and camera as configured), when recorded.
    """

    hand_eye: HandEye
    square_size_fixed: bool
    intrinsics_source: str
    uncertainty: UncertaintyRecord | None
    uncertainty_jacobian: UncertaintyRecord | None
    residuals: ResidualsRecord
    frames: FramesRecord
    robot_pose_corrections: dict
    solver: SolverRecord
    cross_validation: CrossValidationRecord | None = None
    inputs: dict = field(default_factory=dict)
    robot_error: RobotErrorRecord | None = None
    square_prior: SquarePriorRecord | None = None
    intrinsics_given: Intrinsics | None = field(default=None, compare=False)
    warnings: tuple[str, ...] = ()
    path: Path | None = field(default=None, compare=False)
    frame_names: FrameNames = field(default_factory=FrameNames)
    tcp_offset: TcpOffsetRecord | None = None
    cell: dict = field(default_factory=dict)

    # ---- facts used by validate and report ------------------------------------------------
    @property
    def setup(self) -> Setup:
        return self.hand_eye.setup

    @property
    def where(self) -> str:
        return str(self.path) if self.path is not None else "calibration"

    @property
    def session_id(self) -> str | None:
        value = self.inputs.get("session_id")
        return None if value is None else str(value)

    @property
    def nominal_square_size_mm(self) -> float | None:
        value = self.inputs.get("nominal_square_size_mm")
        return None if value is None else float(value)

    def named_transforms(self):
        """The transforms under the cell's frame names, the camera's to publish first
        (:func:`~armcal.capture.store.calibration_frames.camera_transforms`)."""
        he = self.hand_eye
        return camera_transforms(he.setup, he.T_mount_camera, he.T_mount_board,
                                 self.frame_names, self.tcp_offset)

    def frames_seen(self) -> set[str]:
        """Ids of the frames its solve saw: used, rejected, or without a detected board."""
        return self.frames.seen()

    def check_session(self, session) -> None:
        """InputError unless ``session`` has frames and is of this calibration's setup."""
        if session.header.setup != self.setup:
            raise InputError(f"{session.path}: session is {session.header.setup} but "
                             f"{self.where} is an {self.setup} calibration")
        if not session.frames:
            raise InputError(f"{session.path}: the session has no frames")

    def held_out_frames(self, session) -> list:
        """The frames of ``session`` this calibration was not solved from (all of them for
        another session; for its own session, those added after the solve)."""
        same = self.session_id is not None and self.session_id == session.header.session_id
        seen = self.frames_seen() if same else set()
        return [f for f in session.frames if f.id not in seen]

    # ---- building, writing, reading -------------------------------------------------------
    @classmethod
    def from_result(cls, result: CalibrationResult, *, bootstrap: Uncertainty | None,
                    jacobian: Uncertainty | None, inputs: dict, intrinsics_source: str,
                    not_detected: dict, cross_validation=None,
                    extra_warnings: tuple[str, ...] = ()) -> CalibrationFile:
        """The record of a solve (``cross_validation``: a solver CrossValidation or None;
        ``extra_warnings``: findings of the workflow, e.g. about cross-validation)."""
        source = INTRINSICS_SOURCES.get(intrinsics_source, intrinsics_source)
        source += (", then refined jointly with the hand-eye solve" if result.intrinsics_refined
                   else ", held fixed")
        primary = bootstrap or jacobian
        obs = result.observability
        solver = SolverRecord(
            bool(result.converged), result.message, result.cost, result.initial_method,
            float(result.initial_cost), float(result.final_cost), int(result.iterations),
            None if result.robot_sigma_translation_m is None
            else round(result.robot_sigma_translation_m * 1000, 6),
            None if result.robot_sigma_rotation_rad is None
            else round(float(np.degrees(result.robot_sigma_rotation_rad)), 6),
            result.options.to_dict(),
            None if obs is None else {
                "n_frames": obs.n_frames, "max_rotation_deg": round(obs.max_rotation_deg, 3),
                "axis_spread_deg": round(obs.axis_spread_deg, 3),
                "condition_number": None if obs.condition_number is None
                else float(f"{obs.condition_number:.4g}"),
                "weak_parameters": list(obs.weak_parameters), "notes": list(obs.notes)})
        solver = dataclasses.replace(solver, start_shift_mm=result.start_shift_mm,
                                     start_shift_deg=result.start_shift_deg,
                                     pose_model=result.pose_model)
        frames = FramesRecord(
            tuple(result.used_frames),
            tuple(FrameNote(r.frame_id, r.reason) for r in result.rejected_frames),
            tuple(FrameNote(k, v) for k, v in not_detected.items()),
            tuple(FrameNote(p.frame_id, p.reason, p.corner_id) for p in result.rejected_points))
        corrections = {fid: PoseCorrection(np.asarray(d[:3]) * 1000, np.degrees(d[3:]))
                       for fid, d in result.pose_corrections.items()}
        record = cls(
            result.hand_eye, bool(result.square_size_fixed), source,
            uncertainty_record(primary) if primary is not None else None,
            uncertainty_record(jacobian) if bootstrap is not None and jacobian is not None
            else None,
            ResidualsRecord(result.rms_px, result.corner_sigma_posterior_px,
                            dict(result.per_frame_rms_px), result.rms_reported_px,
                            result.n_corners_used, result.n_corners_total,
                            result.cost == "robust"),
            frames, corrections, solver,
            None if cross_validation is None else CrossValidationRecord.of(cross_validation),
            dict(inputs), _robot_error(result, bootstrap or jacobian), _square_prior(result),
            result.intrinsics_given if result.intrinsics_refined else None,
            tuple(result.warnings) + tuple(extra_warnings))
        # what the file will say, exactly (rounded as written)
        return cls.from_dict(record.to_dict())

    def with_session_facts(self, session, names: FrameNames | None = None) -> CalibrationFile:
        """This record with the session's TCP offset (from its frame records) and cell, and the
        frame names ``names`` (None: keep), as the file will say them."""
        record = dataclasses.replace(self, frame_names=names or self.frame_names,
                                     tcp_offset=tcp_offset_from_frames(session.frames),
                                     cell=cell_of_session(session.header))
        return CalibrationFile.from_dict(record.to_dict(), self.where, self.path)

    def to_dict(self) -> dict:
        """The file's mapping: docs/design.md "Calibration file" (contract keys first)."""
        he = self.hand_eye
        data: dict = {"format": FILE_FORMAT, "format_version": FILE_VERSION,
                      "setup": he.setup.value}
        for name, T in he.transforms.items():
            data[name] = transform_entry(name, T, self.frame_names)
        data["frame_names"] = self.frame_names.to_dict()
        data["tcp_offset"] = self.tcp_offset.to_dict() if self.tcp_offset is not None else \
            {"ur_pose": None, "source": "unknown: not recorded with this solve"}
        data["ros_transforms"] = {n.key: n.to_dict() for n in self.named_transforms()}
        data["conventions"] = {"camera": OPTICAL_MEANING, "rpy_rad": RPY_CONVENTION,
                               "rotation_vector_rad": "axis times angle (UR rx, ry, rz), not "
                                                      "roll-pitch-yaw",
                               "quaternion_xyzw": "Hamilton (x, y, z, w), w >= 0"}
        if self.cell:
            data["cell"] = dict(self.cell)
        data["square_size"] = round(float(he.square_size), 9)
        data["square_size_fixed"] = bool(self.square_size_fixed)
        data["intrinsics"] = intrinsics_to_dict(he.intrinsics)
        data["intrinsics_source"] = self.intrinsics_source
        if self.intrinsics_given is not None:
            data["intrinsics_given"] = intrinsics_to_dict(self.intrinsics_given)
            data["intrinsics_change"] = _intrinsics_change(self.intrinsics_given, he.intrinsics)
        if self.square_prior is not None:
            data["square_size_prior"] = self.square_prior.to_dict()
        data["uncertainty"] = self.uncertainty.to_dict() if self.uncertainty is not None \
            else {"method": "none", "measures": "not computed"}
        if self.uncertainty_jacobian is not None:
            data["uncertainty_jacobian"] = self.uncertainty_jacobian.to_dict()
        if self.robot_error is not None:
            data["robot_error"] = self.robot_error.to_dict()
        data["residuals"] = self.residuals.to_dict()
        if self.cross_validation is not None:
            data["cross_validation"] = self.cross_validation.to_dict()
        data["frames"] = self.frames.to_dict()
        data["robot_pose_corrections"] = {k: v.to_dict()
                                          for k, v in self.robot_pose_corrections.items()}
        data["solver"] = self.solver.to_dict()
        data["easy_handeye"] = _easy_handeye(self)
        data["warnings"] = list(self.warnings)
        data["inputs"] = dict(self.inputs)
        return data

    @classmethod
    def from_dict(cls, data, where: str = "calibration", path: Path | None = None
                  ) -> CalibrationFile:
        """Read a calibration mapping; InputError naming ``where`` and the key on anything
        wrong. Files of the contract's minimal layout (setup, transforms, square_size,
        intrinsics) are read too, with empty residuals and frames."""
        f = Fields(data, where)
        if f.has("format") and f.raw("format") != FILE_FORMAT:
            raise InputError(f"{where}: not an armcal calibration (format is "
                             f"{f.raw('format')!r}, expected {FILE_FORMAT!r})")
        if f.has("format_version") and f.raw("format_version") != FILE_VERSION:
            raise InputError(f"{where}: calibration format version {f.raw('format_version')!r}"
                             f" is not supported (this armcal reads version {FILE_VERSION})")
        setup = Setup.parse(f.need("setup"), f"{where}: 'setup'")
        transforms = {name: read_transform(f, name) for name in setup.transform_names}
        square = f.number("square_size")
        if not 0 < square < 1:
            raise InputError(f"{where}: 'square_size' must be a length in metres, got {square!r}")
        intrinsics = intrinsics_from_dict(f.need("intrinsics"), f"{where}: intrinsics")
        hand_eye = HandEye.from_named(setup, transforms, square, intrinsics)

        def uncertainty(key):
            if not f.has(key) or (f.raw(key) or {}).get("method") == "none":
                return None
            return UncertaintyRecord.from_dict(f.section(key), setup.transform_names)
        residuals = ResidualsRecord.from_dict(f.section("residuals")) if f.has("residuals") \
            else ResidualsRecord(float("nan"), float("nan"), {})
        frames = FramesRecord.from_dict(f.section("frames")) if f.has("frames") \
            else FramesRecord(())
        corr_f = f.section("robot_pose_corrections") if f.has("robot_pose_corrections") else None
        corrections = {} if corr_f is None else {
            str(k): PoseCorrection.from_dict(corr_f.section(k)) for k in corr_f.data}
        solver = SolverRecord.from_dict(f.section("solver")) if f.has("solver") else \
            SolverRecord(True, "not recorded", "unknown", "unknown", float("nan"), float("nan"),
                         0, None, None)
        cv = CrossValidationRecord.from_dict(f.section("cross_validation")) \
            if f.has("cross_validation") else None
        inputs = f.raw("inputs") or {}
        if not isinstance(inputs, dict):
            raise InputError(f"{where}: 'inputs' must be a mapping")
        warnings = f.raw("warnings") or []
        if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
            raise InputError(f"{where}: 'warnings' must be a list of strings")
        robot = RobotErrorRecord.from_dict(f.section("robot_error")) \
            if f.has("robot_error") else None
        square = SquarePriorRecord.from_dict(f.section("square_size_prior")) \
            if f.has("square_size_prior") else None
        given = intrinsics_from_dict(f.need("intrinsics_given"), f"{where}: intrinsics_given") \
            if f.has("intrinsics_given") else None
        names = FrameNames.from_dict(f.section("frame_names")) if f.has("frame_names") \
            else FrameNames()
        tcp = TcpOffsetRecord.from_dict(f.section("tcp_offset")) if f.has("tcp_offset") \
            else None
        cell = f.raw("cell") or {}
        if not isinstance(cell, dict):
            raise InputError(f"{where}: 'cell' must be a mapping")
        return cls(hand_eye, f.flag("square_size_fixed", False),
                   f.text("intrinsics_source", "not recorded"), uncertainty("uncertainty"),
                   uncertainty("uncertainty_jacobian"), residuals, frames, corrections, solver,
                   cv, dict(inputs), robot, square, given, tuple(warnings), path,
                   frame_names=names, tcp_offset=tcp, cell=dict(cell))


def load_calibration(path: Path) -> CalibrationFile:
    """Read a calibration YAML (InputError naming the file and key on anything wrong)."""
    path = Path(path)
    return CalibrationFile.from_dict(load_yaml(path, "calibration file"), str(path), path)


def save_calibration(path: Path, calibration: CalibrationFile) -> None:
    """Write the calibration YAML atomically."""
    save_yaml(Path(path), calibration.to_dict())
