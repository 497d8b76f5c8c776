"""The report's verdict banner (READY / NOT READY / NOT VALIDATED, with the reasons and what to
read before deploying) and the calibration under the cell's frame names (ROS), with RPY.

- NOT READY: validation on fresh poses failed, or the optimiser did not converge;
- NOT VALIDATED: no session of fresh poses was validated on (nothing else is wrong);
- READY: validation passed within the thresholds and the solve converged.

Warnings (rejected frames, weakly determined parameters, held-out error well above the
in-sample one, the calibration file's ``warnings``, an unknown TCP offset eye-in-hand) never
make a calibration ready or not by themselves: they are listed under the verdict to be read.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armcal.capture.store.calibration_frames import OPTICAL_MEANING, RPY_CONVENTION, rpy_of
from armcal.core.frames import Setup
from armcal.core.transforms import quaternion_of

#: A held-out RMS this many times the in-sample one is styled as a warning.
HELD_OUT_GAP = 2.0

CSS = """
.banner{border:2px solid;border-radius:8px;padding:12px 18px;margin:14px 0 10px}
.banner .state{font-size:2em;font-weight:800;letter-spacing:.04em}
.banner ul{margin:.3em 0 .2em 1.2em;padding:0}.banner li{margin:.15em 0}
.banner.ready{background:#e3f4e6;border-color:#11702a}.banner.ready .state{color:#11702a}
.banner.notready{background:#fde7e5;border-color:#b3261e}.banner.notready .state{color:#b3261e}
.banner.notvalidated{background:#fff3d6;border-color:#a05a00}
.banner.notvalidated .state{color:#a05a00}
.banner .checks{margin-top:.5em;border-top:1px solid rgba(0,0,0,.15);padding-top:.4em}
tr.warnrow td{background:#fff1cc}.warntext{color:#9a4a00;font-weight:bold}
td.warncell{background:#fff1cc;color:#9a4a00;font-weight:bold}
"""


@dataclass
class Verdict:
    """READY, NOT READY or NOT VALIDATED; why; and the warnings to read anyway."""

    state: str
    reasons: list[str]
    checks: list[str] = field(default_factory=list)

    @property
    def css_class(self) -> str:
        return self.state.lower().replace(" ", "")


def held_out_ratio(cv) -> float | None:
    return cv.held_out_rms_px / cv.in_sample_rms_px if cv is not None and \
        cv.in_sample_rms_px else None


def verdict_of(data) -> Verdict:
    """The verdict of a report's data
    (:class:`~armcal.capture.workflows.report_data.ReportData`)."""
    cal, v = data.calibration, data.validation
    rep = v.report if v is not None else None
    blockers = []
    if rep is not None and not rep.passed:
        blockers.append(f"validation FAILED on {len(rep.frames)} fresh frames: "
                        + "; ".join(rep.failures) + f" (RMS {rep.rms_mm:.3f} mm at the board)")
    if not cal.solver.converged:
        blockers.append(f"the optimiser did not converge: {cal.solver.message}")
    if cal.verdict is not None and cal.verdict.needs_attention:
        blockers += [f"the solve needs attention: {r}" for r in cal.verdict.reasons]
    if blockers:
        state, reasons = "NOT READY", blockers
    elif rep is None:
        state, reasons = "NOT VALIDATED", [
            "no session of fresh poses was validated on: the in-sample fit says nothing about "
            "a new pose; capture one (armcal validate CAL SESSION --live) or pass --validation"]
    else:
        limits = ", ".join(f"{k} <= {val:g}" for k, val in rep.thresholds.items())
        state, reasons = "READY", [
            f"validation PASSED on {len(rep.frames)} fresh frames: RMS {rep.rms_mm:.3f} mm at the "
            f"board, 95th percentile {rep.p95_mm:.3f} mm, {rep.rms_px:.3f} px (limits {limits})",
            "the optimiser converged"]
    return Verdict(state, reasons, _checks(data))


def _checks(data) -> list[str]:
    cal = data.calibration
    names = {f.frame_id: f.image_name for f in data.frames}
    out = []
    for note in cal.frames.rejected:
        name = names.get(note.frame)
        out.append(f"frame {note.frame}{f' ({name})' if name else ''} rejected: {note.reason}")
    for p in cal.solver.weak_parameters:
        out.append(f"weakly determined by these poses: {p}")
    ratio = held_out_ratio(cal.cross_validation)
    if ratio is not None and ratio >= HELD_OUT_GAP:
        cv = cal.cross_validation
        out.append(f"held-out RMS {cv.held_out_rms_px:.4f} px is {ratio:.1f} times the in-sample "
                   f"{cv.in_sample_rms_px:.4f} px: frames left out are predicted worse than the "
                   "fit suggests")
    out += [f"calibration file: {w}" for w in cal.warnings]
    if cal.verdict is not None:
        out += [f"calibration verdict: {n}" for n in cal.verdict.notes]
    if cal.setup is Setup.EYE_IN_HAND and (cal.tcp_offset is None or
                                           cal.tcp_offset.ur_pose is None):
        why = cal.tcp_offset.source if cal.tcp_offset is not None else "not recorded"
        out.append(f"TCP offset {why}: the camera is known on the TCP only, not on the flange")
    if data.validation is not None:
        out += [f"validation frame {m}: board not found" for m in data.validation.missing]
    return out


def banner(data, e) -> str:
    """The banner's HTML (``e`` escapes text)."""
    verdict = verdict_of(data)
    items = "".join(f"<li>{e(r)}</li>" for r in verdict.reasons)
    checks = ""
    if verdict.checks:
        checks = (f"<div class='checks'><b>Read before deploying ({len(verdict.checks)}):</b>"
                  "<ul>" + "".join(f"<li class='warntext'>{e(c)}</li>" for c in verdict.checks)
                  + "</ul></div>")
    return (f"<div class='banner {verdict.css_class}' id='verdict' data-verdict="
            f"'{e(verdict.state)}'><div class='state'>{e(verdict.state)}</div><ul>{items}</ul>"
            f"{checks}</div>")


def named_transforms(cal, e, table) -> str:
    """The calibration under the cell's frame names (what ROS users paste), with RPY."""
    n = cal.frame_names
    rows = []
    for tf in cal.named_transforms():
        rpy = np.degrees(rpy_of(tf.T))
        rows.append([f"<b>{e(tf.key)}</b>", f"<code>{e(tf.parent)}</code>",
                     f"<code>{e(tf.child)}</code>", *(f"{v:.3f}" for v in tf.T[:3, 3] * 1000),
                     *(f"{v:.4f}" for v in rpy),
                     f"<code>{e(' '.join(f'{v:.6f}' for v in quaternion_of(tf.T)))}</code>",
                     e(tf.meaning)])
    link = n.link_to_optical
    note = (f"Frame names as recorded in the calibration file. The camera frame armcal solves for "
            f"is the {OPTICAL_MEANING}; "
            + (f"the link frame '{n.camera_link}' follows from the {link.name} link-to-optical "
               "transform." if link is not None else
               "no link-to-optical convention was named, so only the optical frame is given "
               "(armcal export --link-to-optical rep103 adds the link frame).")
            + f" Roll-pitch-yaw: {RPY_CONVENTION}. The first row is what armcal export "
            "publishes.")
    return table(["transform", "parent frame", "child frame", "x mm", "y mm", "z mm",
                  "roll deg", "pitch deg", "yaw deg", "quaternion xyzw", "meaning"], rows,
                 left=(0, 1, 2, 9, 10)) + f"<p class='sub'>{e(note)}</p>"


def cards(data, e, num) -> str:
    """The summary tiles under the banner (``e`` escapes, ``num`` formats numbers)."""
    cal = data.calibration
    he = cal.hand_eye
    x_name = he.setup.camera_transform
    t = he.T_mount_camera[:3, 3] * 1000
    unc = cal.uncertainty
    std = unc.transforms[x_name].translation_std_mm if unc is not None else None
    counts = {s: sum(f.status == s for f in data.frames) for s in
              ("used", "rejected", "not detected")}
    cv = cal.cross_validation
    nominal = cal.nominal_square_size_mm
    cards = [
        (f"{' / '.join(f'{v:.1f}' for v in t)} mm", f"camera position ({x_name}, x / y / z)"),
        ("&plusmn; " + " / ".join(f"{v:.3f}" for v in std) + " mm" if std is not None
         else "&ndash;", f"1 std ({e(unc.method if unc is not None else 'none')})"),
        (f"{num(cal.residuals.rms_px, 4)} px", "reprojection RMS (in sample)"),
        (f"{num(cv.held_out_rms_px if cv else None, 4)} px", "held-out RMS (cross-validation)"),
        (f"{he.square_size * 1000:.4f} mm", f"square size (nominal {num(nominal, 4)} mm)"),
        (f"{counts['used']} of {len(data.frames)}",
         f"frames used ({counts['rejected']} rejected, {counts['not detected']} not detected)"),
    ]
    v = data.validation
    if v is not None and v.report is not None:
        verdict = "<span class='pass'>PASS</span>" if v.report.passed else \
            "<span class='fail'>FAIL</span>"
        cards.append((f"{verdict} {v.report.rms_mm:.3f} mm",
                      f"validation RMS at the board, {len(v.report.frames)} fresh frames"))
    else:
        cards.append(("&ndash;", "validation: no session of fresh poses"))
    cards.append(("<span class='pass'>converged</span>" if cal.solver.converged else
                  "<span class='fail'>not converged</span>", "solver"))
    return "<div class='cards'>" + "".join(
        f"<div class='card'><b>{b}</b><span>{s}</span></div>" for b, s in cards) + "</div>"
