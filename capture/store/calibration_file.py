"""The calibration file (docs/design.md, "Calibration file"): one typed record, written by
``armcal solve`` and read back by ``validate``, ``report``, ``plan``, ``export`` and ``capture``.

Its sections ARE the solver's and the analysis' types (:mod:`armcal.solver.fit`,
:mod:`armcal.solver.analysis`, :class:`~armcal.solver.uncertainty.Uncertainty`,
:class:`~armcal.solver.cross_validation.CrossValidation`), written and read by the one mechanism
of :mod:`armcal.core.schema`: a field's name is the key, its rounding a property of the field.
What is written by hand here are the forms of the contract that are not sections: the
transforms in every form (:mod:`~armcal.capture.store.transform_forms`, checked against their
``matrix`` on reading), the intrinsics in the ROS camera_info layout, the frame names and TCP
offset (:mod:`~armcal.capture.store.calibration_frames`) and easy_handeye's layout.
``from_dict`` reads exactly what ``to_dict`` writes (tests/capture/store/
test_calibration_file.py round-trips both ways; files of the last release still load).

Nothing in the file depends on the clock: a re-solve with the same seed writes the same bytes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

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
from armcal.capture.store.fields import Fields
from armcal.capture.store.transform_forms import (  # noqa: F401 - re-exported
    DERIVED_TOLERANCE,
    read_transform,
    transform_entry,
)
from armcal.capture.store.yaml_io import load_yaml, save_yaml
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.core.schema import decode, encode, stored
from armcal.solver import (
    Analysis,
    Convergence,
    CrossValidation,
    Fit,
    FrameNote,
    FrameUse,
    HandEye,
    Intrinsics,
    ObservabilityReport,
    PoseCorrection,
    PoseModelChoice,
    PriorDecision,
    Residuals,
    RobotErrorLevel,
    SolveOptions,
    SquarePrior,
    StartShift,
    Uncertainty,
    Verdict,
    intrinsics_change,
    intrinsics_from_dict,
    intrinsics_to_dict,
)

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


@dataclass(frozen=True)
class SolverReport:
    """The file's ``solver`` section: how the fit converged (:class:`Convergence`, its keys
    in this section), the options, what the data determine, how far the answer moved from the
    closed-form start, and the robot pose model chosen."""

    convergence: Convergence = stored(flatten=True)
    start_shift: StartShift | None = stored(flatten=True, default=None)
    robot_pose_model: PoseModelChoice | None = stored(omit_none=True, default=None)
    options: SolveOptions = stored(default_factory=SolveOptions)
    observability: ObservabilityReport | None = stored(default=None)

    @property
    def converged(self) -> bool:
        return self.convergence.converged

    @property
    def message(self) -> str:
        return self.convergence.message

    @property
    def weak_parameters(self) -> tuple[str, ...]:
        return () if self.observability is None else tuple(self.observability.weak_parameters)


NOT_RECORDED = SolverReport(Convergence(True, "not recorded", "unknown", "unknown",
                                        float("nan"), float("nan"), 0))

#: The file's sections that are read and written by armcal.core.schema: key -> type.
SECTIONS = {"verdict": Verdict | None, "prior_decisions": tuple[PriorDecision, ...],
            "square_size_prior": SquarePrior | None, "uncertainty": Uncertainty | None,
            "uncertainty_jacobian": Uncertainty | None, "robot_error": RobotErrorLevel | None,
            "residuals": Residuals, "cross_validation": CrossValidation | None,
            "frames": FrameUse, "robot_pose_corrections": dict[str, PoseCorrection],
            "solver": SolverReport, "warnings": tuple[str, ...], "inputs": dict, "cell": dict}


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
        square_size_prior: the square size's nominal value, tolerance and solution, or None.
        intrinsics_given: the intrinsics the session came with, when the solve refined them.
        warnings: the solve's findings, one line each (docs/method.md, "Findings").
        path: the file it was read from (None for a record built in memory).
        frame_names: the cell's ROS frame names and the camera's link-to-optical convention.
        tcp_offset: the TCP on the flange the poses were reported with (None: not recorded).
        cell: what identifies the cell (robot and camera as configured), when recorded.
        verdict: ok or needs attention, and why (None: a file from before verdicts).
        prior_decisions: the square size and intrinsics held at their priors or refined.
    """

    hand_eye: HandEye
    square_size_fixed: bool
    intrinsics_source: str
    uncertainty: Uncertainty | None
    uncertainty_jacobian: Uncertainty | None
    residuals: Residuals
    frames: FrameUse
    robot_pose_corrections: dict[str, PoseCorrection]
    solver: SolverReport
    cross_validation: CrossValidation | None = None
    inputs: dict = field(default_factory=dict)
    robot_error: RobotErrorLevel | None = None
    square_size_prior: SquarePrior | None = None
    intrinsics_given: Intrinsics | None = field(default=None, compare=False)
    warnings: tuple[str, ...] = ()
    path: Path | None = field(default=None, compare=False)
    frame_names: FrameNames = field(default_factory=FrameNames)
    tcp_offset: TcpOffsetRecord | None = None
    cell: dict = field(default_factory=dict)
    verdict: Verdict | None = None
    prior_decisions: tuple[PriorDecision, ...] = ()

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

    def transform_entry(self, name: str) -> dict:
        """Transform ``name`` in every form the file writes it in (under the frame names)."""
        return transform_entry(name, self.hand_eye.transforms[name], self.frame_names)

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
    def of_solve(cls, fit: Fit, analysis: Analysis, *, bootstrap: Uncertainty | None,
                 jacobian: Uncertainty | None, inputs: dict, intrinsics_source: str,
                 not_detected: dict) -> CalibrationFile:
        """The record of a solve: the fit, its analysis, its error bars (the bootstrap's first,
        the Jacobian's beside it), what it was computed from (``inputs``), the frames without a
        detected board (``not_detected``: frame id -> why)."""
        source = INTRINSICS_SOURCES.get(intrinsics_source, intrinsics_source)
        source += (", then refined jointly with the hand-eye solve" if fit.intrinsics_refined
                   else ", held fixed")
        frames = dataclasses.replace(fit.frames, not_detected=tuple(
            FrameNote(k, v) for k, v in not_detected.items()))
        solver = SolverReport(fit.convergence, analysis.start_shift, analysis.pose_model,
                              fit.options, analysis.observability)
        return cls(fit.hand_eye, bool(fit.square_size_fixed), source, bootstrap or jacobian,
                   jacobian if bootstrap is not None else None, fit.residuals, frames,
                   fit.pose_corrections(), solver, analysis.cross_validation, dict(inputs),
                   analysis.robot_error, analysis.square_size_prior,
                   fit.intrinsics_given if fit.intrinsics_refined else None,
                   tuple(analysis.findings), verdict=analysis.verdict,
                   prior_decisions=tuple(analysis.prior_decisions))

    def with_session_facts(self, session, names: FrameNames | None = None) -> CalibrationFile:
        """This record with the session's TCP offset (from its frame records) and cell, and the
        frame names ``names`` (None: keep), as the file will say them."""
        return dataclasses.replace(self, frame_names=names or self.frame_names,
                                   tcp_offset=tcp_offset_from_frames(session.frames),
                                   cell=cell_of_session(session.header))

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
            data["cell"] = encode(self.cell)
        data["square_size"] = round(float(he.square_size), 9)
        data["square_size_fixed"] = bool(self.square_size_fixed)
        data["intrinsics"] = intrinsics_to_dict(he.intrinsics)
        data["intrinsics_source"] = self.intrinsics_source
        if self.intrinsics_given is not None:
            data["intrinsics_given"] = intrinsics_to_dict(self.intrinsics_given)
            data["intrinsics_change"] = encode(intrinsics_change(self.intrinsics_given,
                                                                 he.intrinsics))
        for key in SECTIONS:
            if key in ("inputs", "cell"):
                continue
            value = getattr(self, key)
            if value is not None:
                data[key] = encode(value)
            elif key == "uncertainty":
                data[key] = {"method": "none", "measures": "not computed"}
        data["easy_handeye"] = _easy_handeye(self)
        data["inputs"] = encode(self.inputs)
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

        sections = {}
        for key, tp in SECTIONS.items():
            value = data.get(key)
            if key == "uncertainty_jacobian" or key == "uncertainty":
                value = None if (value or {}).get("method") == "none" else value
            if value is not None:
                sections[key] = decode(tp, value, where, key)
        given = intrinsics_from_dict(f.need("intrinsics_given"), f"{where}: intrinsics_given") \
            if f.has("intrinsics_given") else None
        names = FrameNames.from_dict(f.section("frame_names")) if f.has("frame_names") \
            else FrameNames()
        tcp = TcpOffsetRecord.from_dict(f.section("tcp_offset")) if f.has("tcp_offset") \
            else None
        return cls(hand_eye, f.flag("square_size_fixed", False),
                   f.text("intrinsics_source", "not recorded"), sections.get("uncertainty"),
                   sections.get("uncertainty_jacobian"),
                   sections.get("residuals", Residuals(float("nan"))),
                   sections.get("frames", FrameUse(())),
                   sections.get("robot_pose_corrections", {}),
                   sections.get("solver", NOT_RECORDED), sections.get("cross_validation"),
                   sections.get("inputs", {}), sections.get("robot_error"),
                   sections.get("square_size_prior"), given, sections.get("warnings", ()), path,
                   frame_names=names, tcp_offset=tcp, cell=sections.get("cell", {}),
                   verdict=sections.get("verdict"),
                   prior_decisions=sections.get("prior_decisions", ()))


def load_calibration(path: Path) -> CalibrationFile:
    """Read a calibration YAML (InputError naming the file and key on anything wrong)."""
    path = Path(path)
    return CalibrationFile.from_dict(load_yaml(path, "calibration file"), str(path), path)


def save_calibration(path: Path, calibration: CalibrationFile) -> None:
    """Write the calibration YAML atomically."""
    save_yaml(Path(path), calibration.to_dict())
