"""After the solve, before a calibration is written: is the fit gross, and which mistake made it?

:func:`check_gross` runs :func:`armcal.solver.gross.diagnose` on the solve's fit (the thresholds
and the numbers behind them are in that module's docstring). When one of the common input
mistakes (the other setup, inverted poses, the other quaternion order, or a quaternion order
with one of the first two) fits the frames far better than the input as given, it raises
:class:`InputError` (exit 2) naming the mistake and the import that fixes it. Otherwise a gross
fit raises :class:`InputError` with the evidence (the RMS with the poses as reported, the pose
corrections against the arm's class) and what to check, and a fit that is not gross passes.
Tens of px RMS is never a calibration.
"""

from __future__ import annotations

import numpy as np

from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.solver import Alternative, CalibrationProblem, Diagnosis, Fit, diagnose, setup_reading

#: The import option and CSV header of each quaternion order.
_QUATERNION_FIX = {
    "wxyz": "--quaternion-order wxyz (or the CSV header image,x,y,z,qw,qx,qy,qz)",
    "xyzw": "--quaternion-order xyzw (or the CSV header image,x,y,z,qx,qy,qz,qw)",
}
_ORDER_WORDS = {"wxyz": "w, x, y, z", "xyzw": "x, y, z, w"}


def _distances(alt: Alternative, camera_mount: str, board_mount: str) -> str:
    he = alt.hand_eye
    return (f"the camera {np.linalg.norm(he.T_mount_camera[:3, 3]):.2f} m from the "
            f"{camera_mount}, the board {np.linalg.norm(he.T_mount_board[:3, 3]):.2f} m from "
            f"the {board_mount}")


def mistake_message(alt: Alternative, given_px: float, setup: Setup, where: str) -> str:
    """One line naming the mistake ``alt`` undoes and the fix (``given_px``: the RMS as given,
    by the same solve as ``alt.rms_px``)."""
    rms = f"{alt.rms_px:.2f} px RMS with the poses as reported (as given: {given_px:.1f} px)"
    q_how = q_fix = ""
    if alt.quaternion:
        read = "xyzw" if alt.quaternion == "wxyz" else "wxyz"
        q_how = (f" with the quaternions in {_ORDER_WORDS[alt.quaternion]} order (read as "
                 f"{_ORDER_WORDS[read]})")
        q_fix = _QUATERNION_FIX[alt.quaternion]
    if not alt.inverted:
        return f"{where}: the tool rotations fit{q_how} at {rms}: import again with {q_fix}"
    reading = setup_reading(setup, alt) or setup.other
    if reading is not setup:
        other = setup.other
        return (f"{where}: these frames fit {other}{q_how} at {rms}; the session says {setup}: "
                f"import again with --setup {other}{' and ' + q_fix if q_fix else ''} ("
                f"{_distances(alt, other.camera_mount, other.board_mount)}; if the setup is "
                "right, the poses are T_tcp_base: invert them)")
    return (f"{where}: the poses fit as T_tcp_base (inverted){q_how} at {rms}: export "
            f"T_base_tcp, or invert them, and import again{' with ' + q_fix if q_fix else ''} "
            f"(read as {setup}: {_distances(alt, setup.camera_mount, setup.board_mount)}; or "
            f"the setup is {setup.other}, not {setup})")


def gross_message(diagnosis: Diagnosis, where: str) -> str:
    """One line: the fit is gross, the evidence, and what to check (no alternative fits)."""
    g = diagnosis.grossness
    text = f"{where}: the fit is gross: {g.rms_reported_poses_px:.1f} px RMS with the poses as " \
           "reported"
    if g.corrected:
        text += (f", pose corrections up to {g.rotation_max_deg:.1f} deg / "
                 f"{g.translation_max_mm:.0f} mm (median {g.rotation_median_deg:.2f} deg / "
                 f"{g.translation_median_mm:.1f} mm) where a '{g.robot_model}' arm is off by "
                 f"about {g.preset_rotation_deg:.2g} deg / {g.preset_translation_mm:.2g} mm")
    else:
        text += f" ({'; '.join(g.reasons)})"
    tried = [a for a in diagnosis.alternatives if a.rms_px is not None]
    if tried:
        best = tried[0]
        text += (f"; neither the other setup, inverted poses nor the other quaternion order "
                 f"fits (best: {best.name} at {best.rms_px:.1f} px)")
    return text + ": check the pairing of images and poses, the units and the rotation " \
                  "convention"


def check_gross(problem: CalibrationProblem, fit: Fit, where: str = "session",
                setup_name: str | None = None) -> Diagnosis:
    """Raise :class:`InputError` naming the mistake when another reading of the input fits
    (:func:`mistake_message`; tried when the fit is gross or suspect), else when ``fit`` (the
    solve of ``problem``) is gross, with the evidence (:func:`gross_message`). Returns the
    diagnosis otherwise.

    ``where`` starts the message (the session folder); ``setup_name`` is the setup the session
    says (default: the problem's)."""
    diagnosis = diagnose(problem, fit)
    alt = diagnosis.fitting
    if alt is not None:
        setup = Setup.parse(setup_name) if setup_name is not None else problem.setup
        raise InputError(mistake_message(alt, diagnosis.given_rms_px, setup, where))
    if diagnosis.grossness.gross:
        raise InputError(gross_message(diagnosis, where))
    return diagnosis
