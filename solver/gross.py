"""Is a fit gross, and does one of the common input mistakes explain it? (pure)

A gross fit is one no arm of the session's class can explain: the solve had to turn or move
every reported tool pose far beyond what the arm is ever off by, or the frames miss the model by
more than any pose error could move them. Such a fit almost always comes from a mistake in the
input, and three are common and cheap to test, each a transformed copy of the problem
(:func:`alternative_problem`):

- **the other setup** or **inverted poses**: ``--setup`` wrong (eye-to-hand on eye-in-hand data
  or the reverse), or the pose file holding ``T_tcp_base`` instead of ``T_base_tcp``. Both put the
  inverse of the robot pose into the chain (docs/design.md, "The two setups and the chain"):
  ``inv(X) @ T_base_tcp @ Y`` against ``inv(X) @ inv(T_base_tcp) @ Y``, with the same numbers
  ``X``, ``Y``, so the frames cannot tell the two readings apart; the solved geometry can
  (:meth:`Alternative.camera_on_tool`): what is fixed to the tool sits near it (a wrist camera or
  a board on the flange: 0.05-0.3 m), what is fixed to the base is usually farther (a static
  camera or a board in the cell: 0.3-2 m).
- **the other quaternion order**: ``w, x, y, z`` numbers read as ``x, y, z, w`` (a w-first file
  under an x-first header), or the reverse. The stored rotation is then that of the quaternion
  with its components shifted by one place; the translation is unaffected. Permuting a
  quaternion's components keeps the dot product of any two, so the angle between any two tool
  rotations is unchanged and the pairing check cannot see it either.
- the quaternion order together with the inverse chain.

Thresholds (:func:`assess`), with what they were measured against (default solve, ``ur``
preset; docs/method.md, "Robot error"). A fit is gross when any of these holds:

- the median over the used frames of the per-frame pose corrections' rotation exceeds
  ``max(GROSS_ROTATION_FLOOR_DEG, GROSS_PRESET_FACTOR x preset)``, 2 deg for a ``ur`` arm (its
  preset: 0.05 deg per axis); or their translation ``max(GROSS_TRANSLATION_FLOOR_MM, 20 x
  preset)``, 25 mm for a ``ur`` arm (1 mm). Correct data: the KUKA and ABB real sets
  median 0.049 / 0.014 deg (max 0.088 / 0.030) and 0.26 / 0.33 mm; the 24 realistic simulated
  cells of ``bench/bench_realistic.py`` (0.5-3 mm kinematic error, factory intrinsics 0-1.5 %
  off) at most 0.105 deg and 1.64 mm; the worst real arm measured (a Franka set, every frame
  3-6 mm / 0.3-0.65 deg off the others) stays below 1/3 of the floor. Mistakes: the wrong setup,
  inverted poses and either quaternion order on both real sets give medians of 13-64 deg. The
  median, not the maximum, so that a few mispaired frames (rejection's business) do not make a
  set gross;
- with the pose corrections in the model, the in-sample RMS exceeds ``max(GROSS_FIT_FLOOR_PX,
  GROSS_FIT_SIGMAS x corner sigma)``: even corrected poses do not bring the corners home. Correct
  data: 1.0-1.5 corner sigmas (KUKA 0.078 px at 0.053, ABB 0.51 at 0.50, the simulated cells
  0.20-0.22 at 0.15);
- the RMS with the poses as reported, as a view angle (``atan(rms / fx)``), exceeds
  ``GROSS_VIEW_DEG``. An arm's pose error moves the image by at most its rotation error (eye in
  hand: the camera turns with the tool; eye to hand: the board turns about the tool at a lever
  shorter than its distance) plus its translation error over the viewing distance: the worst
  real arm above, 6 mm at 0.3 m, gives about 1.8 deg. Correct data: KUKA 1.63 px at fx 1056
  (0.09 deg), ABB 1.12 px at 1352 (0.05 deg), the simulated cells at most 3.3 px at about 1000
  (0.19 deg); the mistakes 95-502 px on KUKA, 113-419 px on ABB (4.8-27 deg). This is the
  backstop for fits that take the poses as exact (their corrections are zero).

Alternatives are tried when the fit is gross, and also when its RMS with the poses as reported
exceeds ``SUSPECT_VIEW_DEG`` (0.5 deg; correct data at most 0.19): a fit that takes the poses as
exact (``plain`` or ``trimmed`` cost) has no corrections to judge, and its view angle alone does
not separate a mistake from a poor arm (the mistakes on KUKA solved plain: 32-33 px at fx 1056,
1.7 deg). An alternative that fits is evidence enough on its own; a suspect fit that is not
gross and that no alternative explains passes.

An alternative *fits* (:attr:`Diagnosis.fitting`) when its RMS with its poses as reported is at
most ``1 / FIT_RATIO`` of the problem's as given, both by the same plain least-squares solve
(robot poses exact, the intrinsics as given, the square under its prior). Measured: the right
alternative reaches the correct data's own RMS (KUKA 1.07 px, ABB 2.52 px) against 32-33 px
(KUKA) and 148-227 px (ABB) as given, ratios 30-90; the wrong alternatives at best 9.4 px on
KUKA (the square pulled to 42 times its size), 84 px on ABB.

Cost: every alternative's closed-form start (PnP on every frame and OpenCV's seven hand-eye
methods, scored on every frame: 0.05-0.2 s) ranks them; the problem as given and the
``REFINED_ALTERNATIVES`` best are refined (plain, at most ``ALTERNATIVE_MAX_NFEV`` evaluations:
0.02-2 s each). On both real sets the right alternative's start was the best by 30x.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from armcal.core.errors import ArmcalError
from armcal.core.frames import Setup
from armcal.core.transforms import T_from_quaternion, invert_T, quaternion_of
from armcal.solver.fit import Fit
from armcal.solver.handeye import HandEye
from armcal.solver.initial_guess import initial_guess
from armcal.solver.priors import robot_preset
from armcal.solver.problem import CalibrationProblem, Observation, SolveOptions
from armcal.solver.refine import solve

#: Median per-frame pose correction (rotation, deg; translation, mm) beyond which no arm explains
#: a fit: at least these floors, and at least GROSS_PRESET_FACTOR times the arm preset's accuracy.
GROSS_ROTATION_FLOOR_DEG = 2.0
GROSS_TRANSLATION_FLOOR_MM = 25.0
GROSS_PRESET_FACTOR = 20.0
#: In-sample RMS (with the pose corrections) beyond this many corner sigmas, and this many px.
GROSS_FIT_SIGMAS = 20.0
GROSS_FIT_FLOOR_PX = 2.0
#: RMS with the poses as reported, as a view angle atan(rms / fx), beyond which no arm explains it.
GROSS_VIEW_DEG = 3.0
#: A fit whose RMS with the poses as reported exceeds this view angle (deg), gross or not, has
#: its alternatives tried (a fit that takes the poses as exact has no corrections to judge).
SUSPECT_VIEW_DEG = 0.5
#: An alternative fits when its RMS is at most 1 / FIT_RATIO of the problem's as given.
FIT_RATIO = 5.0
#: Alternatives refined after the closed-form ranking, and the refinement's evaluation cap.
REFINED_ALTERNATIVES = 2
ALTERNATIVE_MAX_NFEV = 30
#: The solve that scores the problem as given and each alternative (robot poses exact).
ALTERNATIVE_OPTIONS = SolveOptions(cost="plain", max_nfev=ALTERNATIVE_MAX_NFEV)


@dataclass(frozen=True)
class Grossness:
    """What :func:`assess` measured on a fit, against its limits.

    Attributes:
        gross: some limit is exceeded; reasons: one phrase per exceeded limit.
        suspect: gross, or the view angle beyond ``SUSPECT_VIEW_DEG``: worth trying the
            alternatives.
        rms_px: in-sample RMS (px); rms_reported_poses_px: with the poses as reported (px).
        view_deg: ``rms_reported_poses_px`` as a view angle, ``atan(rms / fx)`` (deg).
        corner_sigma_px: the corner noise the fit weighted with (px per coordinate).
        corrected: the fit corrected the robot poses (else the correction numbers are 0).
        rotation_median_deg, rotation_max_deg: of the per-frame pose corrections' angles.
        translation_median_mm, translation_max_mm: of their lengths.
        rotation_limit_deg, translation_limit_mm, fit_limit_px, view_limit_deg: the limits.
        robot_model: the arm preset's name; preset_rotation_deg, preset_translation_mm: its
            per-axis absolute accuracy.
    """

    gross: bool
    reasons: tuple[str, ...]
    suspect: bool
    rms_px: float
    rms_reported_poses_px: float
    view_deg: float
    corner_sigma_px: float
    corrected: bool
    rotation_median_deg: float
    rotation_max_deg: float
    translation_median_mm: float
    translation_max_mm: float
    rotation_limit_deg: float
    translation_limit_mm: float
    fit_limit_px: float
    view_limit_deg: float
    robot_model: str
    preset_rotation_deg: float
    preset_translation_mm: float


def assess(fit: Fit) -> Grossness:
    """Measure ``fit`` against the limits of the module docstring."""
    preset = robot_preset(fit.options.robot_model)
    preset_deg = float(np.degrees(preset.rotation_rad))
    preset_mm = preset.translation_m * 1000.0
    c = np.asarray(fit.corrections_theta, float).reshape(-1, 6)
    corrected = fit.robot_sigma is not None and c.size > 0
    ang = np.degrees(np.linalg.norm(c[:, 3:], axis=1)) if corrected else np.zeros(1)
    mm = np.linalg.norm(c[:, :3], axis=1) * 1000.0 if corrected else np.zeros(1)
    rms = float(fit.residuals.rms_px)
    reported = fit.residuals.rms_reported_poses_px
    reported = rms if reported is None else float(reported)
    fx = float(fit.hand_eye.intrinsics.K[0, 0])
    view = float(np.degrees(np.arctan2(reported, fx)))
    sigma = float(fit.corner_sigma_weight_px)
    rot_limit = max(GROSS_ROTATION_FLOOR_DEG, GROSS_PRESET_FACTOR * preset_deg)
    mm_limit = max(GROSS_TRANSLATION_FLOOR_MM, GROSS_PRESET_FACTOR * preset_mm)
    fit_limit = max(GROSS_FIT_FLOOR_PX, GROSS_FIT_SIGMAS * sigma) if np.isfinite(sigma) \
        else GROSS_FIT_FLOOR_PX
    reasons = []
    if corrected and np.median(ang) > rot_limit:
        reasons.append(f"the median pose correction turns the tool {np.median(ang):.1f} deg "
                       f"(limit {rot_limit:g})")
    if corrected and np.median(mm) > mm_limit:
        reasons.append(f"the median pose correction moves the tool {np.median(mm):.0f} mm "
                       f"(limit {mm_limit:g})")
    if corrected and rms > fit_limit:
        reasons.append(f"{rms:.1f} px RMS even with the pose corrections (limit "
                       f"{fit_limit:.1f})")
    if view > GROSS_VIEW_DEG:
        reasons.append(f"{reported:.1f} px RMS with the poses as reported, {view:.1f} deg of "
                       f"view (limit {GROSS_VIEW_DEG:g})")
    return Grossness(bool(reasons), tuple(reasons), bool(reasons) or view > SUSPECT_VIEW_DEG,
                     rms, reported, view, sigma, corrected,
                     float(np.median(ang)), float(ang.max()), float(np.median(mm)),
                     float(mm.max()), rot_limit, mm_limit, fit_limit, GROSS_VIEW_DEG,
                     preset.name, preset_deg, preset_mm)


#: Quaternion readings: the order the file's numbers really had -> the shift of the stored
#: (x, y, z, w) components that recovers them (numpy.roll). "wxyz": w-first numbers were read
#: as x-first, so stored = (w, x, y, z) of the truth; "xyzw": x-first numbers were read as
#: w-first, so stored = (y, z, w, x).
QUATERNION_FIX_SHIFT = {"wxyz": -1, "xyzw": 1}


def reread_quaternion(T: np.ndarray, really: str) -> np.ndarray:
    """(4, 4) ``T`` with its rotation rebuilt from its quaternion's numbers read in the order
    ``really`` (``"wxyz"`` or ``"xyzw"``) instead of the order they were read in; the
    translation (m) is unchanged. The quaternion's sign does not matter (q and -q are one
    rotation)."""
    q = quaternion_of(T)
    return T_from_quaternion(np.roll(q, QUATERNION_FIX_SHIFT[really]), np.asarray(T)[:3, 3])


def misread_quaternion(T: np.ndarray, really: str) -> np.ndarray:
    """The mistake :func:`reread_quaternion` undoes (for tests and benches): ``T``'s rotation as
    it is stored when quaternion numbers in the order ``really`` are read in the other order."""
    q = quaternion_of(T)
    return T_from_quaternion(np.roll(q, -QUATERNION_FIX_SHIFT[really]), np.asarray(T)[:3, 3])


@dataclass(frozen=True)
class Alternative:
    """One reading of the input, scored.

    Attributes:
        inverted: the robot poses enter the chain inverted (the other setup, or the poses are
            ``T_tcp_base``; see the module docstring).
        quaternion: None (the rotations as stored), or the order ``"wxyz"`` / ``"xyzw"`` the
            quaternion numbers really had.
        start_rms_px: RMS (px) of its closed-form start over every frame (inf: none).
        rms_px: RMS (px) of its plain solve with its poses as reported (None: not refined).
        hand_eye: that solve's answer, in the problem's setup (None: not refined).
        error: why it could not be solved, if it could not.
    """

    inverted: bool
    quaternion: str | None
    start_rms_px: float
    rms_px: float | None = None
    hand_eye: HandEye | None = None
    error: str | None = None

    @property
    def name(self) -> str:
        parts = (["inverse chain"] if self.inverted else []) + \
            ([f"quaternions {self.quaternion}"] if self.quaternion else [])
        return ", ".join(parts) or "as given"

    @property
    def camera_on_tool(self) -> bool | None:
        """For an inverse-chain reading, whether the geometry puts the camera on the tool: its
        solved translation is shorter than the board's (what is fixed to the tool sits near
        it). None when not solved."""
        if self.hand_eye is None:
            return None
        return bool(np.linalg.norm(self.hand_eye.T_mount_camera[:3, 3])
                    < np.linalg.norm(self.hand_eye.T_mount_board[:3, 3]))


def alternative_problem(problem: CalibrationProblem, inverted: bool,
                        quaternion: str | None) -> CalibrationProblem:
    """``problem`` with every ``T_base_tcp`` re-read in ``quaternion`` order (None: as stored),
    then inverted if ``inverted``. The setup is kept: the other setup is the inverse chain."""

    def pose(T: np.ndarray) -> np.ndarray:
        T = reread_quaternion(T, quaternion) if quaternion else T
        return invert_T(T) if inverted else T

    obs = tuple(Observation(o.frame_id, pose(o.T_base_tcp), o.corner_ids, o.corners_px)
                for o in problem.observations)
    return dataclasses.replace(problem, observations=obs)


READINGS = tuple((inv, q) for q in (None, "wxyz", "xyzw") for inv in (False, True)
                 if inv or q)


@dataclass(frozen=True)
class Diagnosis:
    """What :func:`diagnose` found.

    Attributes:
        grossness: :func:`assess` of the fit.
        as_given: the problem as given, scored like the alternatives (None when not suspect:
            nothing was tried).
        alternatives: every reading of :data:`READINGS`, best first (by refined RMS, then by
            start RMS).
    """

    grossness: Grossness
    as_given: Alternative | None = None
    alternatives: tuple[Alternative, ...] = ()

    @property
    def given_rms_px(self) -> float:
        """The RMS (px) as given that alternatives are compared with: the as-given plain
        solve's, or (when it failed) the fit's with the poses as reported."""
        if self.as_given is not None and self.as_given.rms_px is not None:
            return self.as_given.rms_px
        return self.grossness.rms_reported_poses_px

    @property
    def fitting(self) -> Alternative | None:
        """The best alternative when it fits (RMS at most ``1 / FIT_RATIO`` of
        :attr:`given_rms_px`), else None."""
        if not self.alternatives:
            return None
        best = self.alternatives[0]
        if best.rms_px is None or not np.isfinite(self.given_rms_px):
            return None
        return best if best.rms_px * FIT_RATIO <= self.given_rms_px else None


def _score(problem: CalibrationProblem, inverted: bool, quaternion: str | None,
           refine: bool, guess=None) -> tuple[Alternative, object]:
    p = alternative_problem(problem, inverted, quaternion)
    try:
        guess = guess or initial_guess(p)
    except ArmcalError as exc:
        return Alternative(inverted, quaternion, float("inf"), error=str(exc)), None
    start = float(guess.candidates[guess.method].rms_px)
    if not refine:
        return Alternative(inverted, quaternion, start), guess
    try:
        fit = solve(p, ALTERNATIVE_OPTIONS, guess=guess)
    except ArmcalError as exc:
        return Alternative(inverted, quaternion, start, error=str(exc)), guess
    return Alternative(inverted, quaternion, start, float(fit.residuals.rms_px),
                       fit.hand_eye), guess


def try_alternatives(problem: CalibrationProblem
                     ) -> tuple[Alternative, tuple[Alternative, ...]]:
    """(the problem as given, every alternative reading best first), scored as the module
    docstring says: all by their closed-form start, the as-given problem and the
    ``REFINED_ALTERNATIVES`` best starts by a plain solve."""
    given, _ = _score(problem, False, None, refine=True)
    ranked = sorted(((_score(problem, inv, q, refine=False)) for inv, q in READINGS),
                    key=lambda ag: ag[0].start_rms_px)
    out = [(_score(problem, a.inverted, a.quaternion, refine=True, guess=g)[0]
            if k < REFINED_ALTERNATIVES and g is not None else a)
           for k, (a, g) in enumerate(ranked)]
    out.sort(key=lambda a: (a.rms_px is None, a.rms_px if a.rms_px is not None else 0.0,
                            a.start_rms_px))
    return given, tuple(out)


def diagnose(problem: CalibrationProblem, fit: Fit) -> Diagnosis:
    """:func:`assess` ``fit``; when it is suspect (gross, or beyond ``SUSPECT_VIEW_DEG``),
    score the alternatives of ``problem`` (the problem ``fit`` solved). Pure (solves copies;
    ``problem`` and ``fit`` are unchanged)."""
    g = assess(fit)
    if not g.suspect:
        return Diagnosis(g)
    with warnings.catch_warnings():
        # a wrong reading's closed forms may be degenerate (NaN rotations): initial_guess
        # scores those as failed, numpy's and scipy's warnings about them say nothing more
        warnings.simplefilter("ignore", RuntimeWarning)
        given, alternatives = try_alternatives(problem)
    return Diagnosis(g, given, alternatives)


def setup_reading(setup: Setup, alternative: Alternative) -> Setup | None:
    """For an inverse-chain alternative, the setup its geometry points to (the camera on the
    tool: eye-in-hand); None when unknown."""
    on_tool = alternative.camera_on_tool
    if not alternative.inverted or on_tool is None:
        return None
    return Setup.EYE_IN_HAND if on_tool else Setup.EYE_TO_HAND
