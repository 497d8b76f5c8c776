"""The terminal summary of a calibration (``solve``, ``capture``, ``demo``)."""

from __future__ import annotations

import numpy as np
from rich.table import Table

from armcal.capture.cli.terminal import console, say, warn
from armcal.core.transforms import rotvec_of

# ``cal`` below is a calibration file's record (armcal.capture.store.calibration_file
# .CalibrationFile), handed over by a workflow: the CLI imports nothing of the store.


def _transforms_table(cal) -> Table:
    he, unc = cal.hand_eye, cal.uncertainty
    table = Table(title=f"calibration ({he.setup})")
    for column in ("transform", "x mm", "y mm", "z mm", "rx deg", "ry deg", "rz deg"):
        table.add_column(column, justify="right" if column != "transform" else "left")
    for name, T in he.transforms.items():
        rv = np.degrees(rotvec_of(T))
        table.add_row(name, *(f"{v * 1000:.2f}" for v in T[:3, 3]), *(f"{v:.3f}" for v in rv))
        if unc is not None and name in unc.transforms:
            axis = unc.transforms[name]
            table.add_row(f"  +- 1 std ({unc.method})",
                          *(f"{v:.3f}" for v in axis.translation_std_mm),
                          *(f"{v:.4f}" for v in axis.rotation_std_deg))
    return table


def print_summary(cal) -> None:
    """Transforms with error bars and what they include, square size against nominal, the
    arm's error level, residuals (labelled), intrinsics, frames and warnings."""
    he, unc = cal.hand_eye, cal.uncertainty
    console.print(_transforms_table(cal))
    for name in he.transforms:  # rx/ry/rz above are a rotation vector, not RPY
        entry = cal.transform_entry(name)
        r, p, y = np.degrees(entry["rpy_rad"])
        say(f"{name} ({entry['parent_frame']} -> {entry['child_frame']}): roll {r:.4f} pitch "
            f"{p:.4f} yaw {y:.4f} deg (ROS fixed-axis XYZ = tf2 setRPY, URDF rpy)")
    if unc is not None:
        say(f"error bars ({unc.method}): {unc.measures}")
    std = unc.square_size_std_mm if unc is not None else float("nan")
    nominal = cal.nominal_square_size_mm
    rel = f" ({(he.square_size * 1000 / nominal - 1):+.2%})" if nominal else ""
    prior = cal.square_size_prior
    tol = prior.tolerance if prior is not None else None
    say(f"square size: {he.square_size * 1000:.4f} mm +- {std:.4f} mm"
        f"{', fixed' if cal.square_size_fixed else ''}; nominal "
        f"{nominal if nominal is not None else float('nan'):.4f} mm{rel}"
        + (f", tolerance {tol:.2%}" if tol else ""))
    robot = cal.robot_error
    if robot is not None:
        how = "estimated from the frames" if robot.estimated_from_frames else "given"
        options = cal.solver.options
        say(f"arm pose error per axis: {robot.translation_mm:.3f} mm / {robot.rotation_deg:.4f} "
            f"deg ({how}; preset '{robot.model}' {options.robot_sigma_translation_m * 1e3:g} mm"
            f" / {np.degrees(options.robot_sigma_rotation_rad):g} deg); largest correction "
            f"{robot.max_correction_mm:.2f} mm / {robot.max_correction_deg:.3f} deg")
    res, cv = cal.residuals, cal.cross_validation
    corners = (f" over {res.n_corners_used} of {res.n_corners_total} corners"
               if res.n_corners_used is not None else "")
    pose_model = cal.solver.robot_pose_model
    exact = pose_model is not None and pose_model.chosen == "poses as reported"
    line = (f"reprojection RMS {res.rms_px:.3f} px in sample ("
            f"{'poses as reported' if exact else 'after pose corrections'}{corners}, "
            f"{len(cal.frames.used)} frames)")
    if res.rms_reported_poses_px is not None and not exact:
        line += f"; {res.rms_reported_poses_px:.3f} px with the poses as reported"
    if cv is not None:
        line += f"; {cv.held_out_rms_px:.3f} px held out ({cv.folds}-fold cross-validation)"
    say(line)
    if pose_model is not None:
        other = pose_model.held_out_reported_px
        say(f"robot pose model: {pose_model.chosen}, chosen by cross-validation (held out "
            f"{pose_model.held_out_corrections_px:.3f} px with per-frame corrections, "
            f"{'n/a' if other is None else f'{other:.3f}'} px with the poses as reported)")
    say(f"corner noise {res.corner_sigma_px:.3f} px; intrinsics: {cal.intrinsics_source}")
    if cal.intrinsics_given is not None:
        Kg, Ku = cal.intrinsics_given.K, he.intrinsics.K
        start = "given" if cal.intrinsics_source.startswith("given") else "estimated"
        say(f"intrinsics moved from the {start} ones: fx {Ku[0, 0] / Kg[0, 0] - 1:+.2%}, "
            f"fy {Ku[1, 1] / Kg[1, 1] - 1:+.2%}, cx {Ku[0, 2] - Kg[0, 2]:+.1f} px, "
            f"cy {Ku[1, 2] - Kg[1, 2]:+.1f} px")
    shift = cal.solver.start_shift
    if shift is not None:
        say(f"the camera moved {shift.moved_from_closed_form_start_mm:.2f} mm / "
            f"{shift.moved_from_closed_form_start_deg:.3f} deg from the closed-form start "
            f"({cal.solver.convergence.initial_method})")
    for decision in cal.prior_decisions:
        say(f"{decision.quantity}: {decision.decision} ({decision.reason})")
    for note in cal.frames.rejected:
        warn(f"frame {note.frame} rejected: {note.reason}")
    for note in cal.frames.not_detected:
        warn(f"frame {note.frame}: board not found ({note.reason})")
    if not cal.solver.converged:
        warn(f"the optimiser did not report convergence: {cal.solver.message}")
    for name in cal.solver.weak_parameters:
        warn(f"weakly determined by these poses: {name}")
    for message in cal.warnings:
        warn(message)
    if cal.verdict is not None:
        say(f"verdict: {cal.verdict.status}" + (": " + "; ".join(cal.verdict.reasons)
                                                 if cal.verdict.reasons else ""))
        for note in cal.verdict.notes:
            say(f"  note: {note}")
