"""The HTML page of ``armcal report``: one self-contained file (inline CSS and script, images by
relative path), every value escaped. Values in mm, deg and px, with the unit in the column name.
"""

from __future__ import annotations

import html

import numpy as np

from armcal.capture.report.verdict import CSS as VERDICT_CSS
from armcal.capture.report.verdict import (
    HELD_OUT_GAP,
    banner,
    cards,
    held_out_ratio,
    named_transforms,
)
from armcal.capture.store.calibration_file import transform_entry

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;
margin:0;background:#f4f5f7;color:#222;line-height:1.4}
main{max-width:1240px;margin:0 auto;padding:16px 20px 40px}
h1{font-size:1.5em;margin:.2em 0}h2{font-size:1.2em;margin:1.6em 0 .5em;
border-bottom:2px solid #d5d9e0;padding-bottom:.2em}h3{font-size:1em;margin:1em 0 .3em}
.sub{color:#555;font-size:.9em;overflow-wrap:anywhere}
.cards{display:grid;grid-template-columns:repeat(auto-fill,minmax(250px,1fr));gap:10px;
margin:12px 0}
.card{background:#fff;border:1px solid #dde1e7;border-radius:6px;padding:8px 12px}
.card b{display:block;font-size:1.15em}.card>span{color:#555;font-size:.85em}
table{border-collapse:collapse;background:#fff;margin:6px 0 10px;font-size:.86em}
th,td{border:1px solid #dde1e7;padding:3px 7px;text-align:right;white-space:nowrap}
th{background:#eef0f4}td.l,th.l{text-align:left;white-space:normal}
.scroll{overflow-x:auto;max-width:100%}
.pass{color:#11702a;font-weight:bold}.fail{color:#b3261e;font-weight:bold}
.warn{background:#fff6db;border:1px solid #e9d48a;padding:6px 10px;border-radius:4px;
margin:4px 0;font-size:.9em}
figure{margin:8px 0;background:#fff;border:1px solid #dde1e7;border-radius:6px;padding:6px}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figcaption{font-size:.85em;color:#444;margin-top:4px}
.row{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}
.gallery{display:grid;grid-template-columns:repeat(auto-fill,minmax(520px,1fr));gap:10px}
table.frames th{white-space:normal;vertical-align:bottom}
code{font-size:.9em;overflow-wrap:anywhere}
.used{color:#1e6eb4}.rejected{color:#d46a00}.notdet{color:#777}
"""

SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.getElementsByTagName('img'), n = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (imgs[i].complete && imgs[i].naturalWidth > 0) { n++; }
  }
  document.body.setAttribute('data-images-loaded', n + '/' + imgs.length);
});
"""


def e(value) -> str:
    """HTML-escaped text of ``value``."""
    return html.escape(str(value), quote=True)


def num(value, nd: int = 3) -> str:
    """``value`` with ``nd`` decimals, or an en dash for None / non-numbers."""
    if value is None or isinstance(value, bool):
        return "&ndash;" if value is None else e(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return e(value)
    return f"{v:.{nd}f}" if np.isfinite(v) else "&ndash;"


def table(headers, rows, left=(0,), cls: str = "", row_classes=None) -> str:
    """A table; ``rows`` hold already-escaped cell HTML; columns in ``left`` left-aligned;
    ``row_classes``: a class per row ('' for none)."""
    head = "".join(f"<th class='l'>{e(h)}</th>" if i in left else f"<th>{e(h)}</th>"
                   for i, h in enumerate(headers))
    classes = row_classes or [""] * len(rows)
    body = "".join((f"<tr class='{e(k)}'>" if k else "<tr>") + "".join(
        f"<td class='l'>{c}</td>" if i in left else f"<td>{c}</td>" for i, c in enumerate(r))
        + "</tr>" for r, k in zip(rows, classes))
    attr = f" class='{e(cls)}'" if cls else ""
    return f"<div class='scroll'><table{attr}><tr>{head}</tr>{body}</table></div>"


def figure(src: str, caption: str, alt: str, size=None, link: bool = False) -> str:
    """A figure; ``size`` (w, h) px sets the image's natural size and the flex basis, so that
    figures side by side shrink at the same rate; ``link`` opens the PNG on a click."""
    dims, style = "", ""
    if size:
        dims = f" width='{int(size[0])}' height='{int(size[1])}'"
        style = f" style='flex:0 1 {int(size[0]) + 14}px'"
    img = f"<img src='{e(src)}' alt='{e(alt)}'{dims}>"
    if link:
        img = f"<a href='{e(src)}'>{img}</a>"
    return f"<figure{style}>{img}<figcaption>{caption}</figcaption></figure>"


def _uncertainties(cal) -> list:
    return [u for u in (cal.uncertainty, cal.uncertainty_jacobian) if u is not None]


def _transforms(data) -> str:
    cal = data.calibration
    unc = _uncertainties(cal)
    rows, std_rows, extra = [], [], []
    for name, T in cal.hand_eye.transforms.items():
        entry = transform_entry(name, T, cal.frame_names)
        t = T[:3, 3] * 1000
        rv = np.degrees(entry["rotation_vector_rad"])
        rpy = np.degrees(entry["rpy_rad"])
        rows.append([f"<b>{e(name)}</b>", e(f"{entry['parent_frame']} → {entry['child_frame']}"),
                     *(f"{v:.3f}" for v in t), *(f"{v:.4f}" for v in rv),
                     f"{np.linalg.norm(rv):.4f}", *(f"{v:.4f}" for v in rpy)])
        for u in unc:
            if name in u.transforms:
                axis = u.transforms[name]
                std_rows.append([e(name), e(u.method), e(axis.axes),
                                 *(num(v, 3) for v in axis.translation_std_mm),
                                 *(num(v, 4) for v in axis.rotation_std_deg)])
        extra.append([e(name), f"<code>{e(entry['ur_pose'])}</code>",
                      f"<code>{e(entry['quaternion_xyzw'])}</code>",
                      f"<code>{e(entry['ros_static_transform_publisher'])}</code>"])
    out = table(["transform", "parent → child", "x mm", "y mm", "z mm", "rx deg", "ry deg",
                 "rz deg", "angle deg", "roll deg", "pitch deg", "yaw deg"], rows, left=(0, 1))
    out += ("<p class='sub'>Translation of the child frame in the parent frame; rotation as a "
            "rotation vector (rx ry rz: axis &times; angle, deg; not roll-pitch-yaw) and its "
            "angle; roll, pitch, yaw: ROS fixed-axis XYZ (tf2 setRPY, URDF rpy). The camera is "
            "its optical frame (x right, y down, z forward).</p>")
    out += "<h3>In the cell's frames (ROS)</h3>" + named_transforms(cal, e, table)
    out += "<h3>Uncertainty (1 standard deviation)</h3>"
    if std_rows:
        out += table(["transform", "method", "axes", "σ x mm", "σ y mm", "σ z mm",
                      "σ about x deg", "σ about y deg", "σ about z deg"], std_rows,
                     left=(0, 1, 2))
    else:
        out += "<p>No uncertainty was computed (solve with --bootstrap N).</p>"
    out += "<p class='sub'>"
    for u in unc:
        out += f"<b>{e(u.method)}</b>: {e(u.measures)}"
        if u.method == "bootstrap":
            out += (f" ({e(u.n_resamples)} resamples, {e(u.n_failed)} failed, "
                    f"seed {e(u.seed)})")
        out += "<br>"
    out += "</p><h3>The same transforms for other tools</h3>" + table(
        ["transform", "UR pose", "quaternion xyzw", "ROS static_transform_publisher"], extra,
        left=(0, 1, 2, 3))
    return out


def _square_and_intrinsics(data) -> str:
    cal = data.calibration
    nominal = cal.nominal_square_size_mm
    solved = cal.hand_eye.square_size * 1000
    stds = [(u.method, u.square_size_std_mm) for u in _uncertainties(cal)]
    diff = (solved - nominal) / nominal * 100 if nominal else None
    rows = [["solved", f"{solved:.4f}"] + [num(s, 5) for _, s in stds],
            ["nominal (board file)", num(nominal, 4)] + [""] * len(stds),
            ["solved &minus; nominal", f"{solved - nominal:+.4f} ({diff:+.3f} %)" if nominal
             else "&ndash;"] + [""] * len(stds)]
    out = table(["square size", "mm"] + [f"± 1 std, {m} mm" for m, _ in stds], rows)
    if cal.square_size_fixed:
        out += "<p class='sub'>The square size was held fixed (--fix-square-size).</p>"
    intr = cal.hand_eye.intrinsics
    K = intr.K
    std = intr.std or {}
    names = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")[:intr.dist.size]
    values = [("fx", K[0, 0], 2), ("fy", K[1, 1], 2), ("cx", K[0, 2], 2), ("cy", K[1, 2], 2)]
    values += [(n, v, 5) for n, v in zip(names, intr.dist)]
    rows = [["value"] + [num(v, nd) for _, v, nd in values]]
    if std:
        rows.append(["std"] + [num(std.get(n), nd) for n, _, nd in values])
    heads = ["intrinsics"] + [f"{n} px" if n in ("fx", "fy", "cx", "cy") else n
                              for n, _, _ in values]
    return (f"<div class='row'><div>{out}</div><div><p class='sub'>{intr.width} &times; "
            f"{intr.height} px; source: {e(cal.intrinsics_source)}</p>"
            f"{table(heads, rows)}</div></div>")


def _solver(data) -> str:
    cal = data.calibration
    s = cal.solver
    c, obs, res, robot = s.convergence, s.observability, cal.residuals, cal.robot_error
    rows = [["converged", "<span class='pass'>yes</span>" if s.converged else
             "<span class='fail'>no</span>"], ["message", e(s.message)],
            ["cost function", e(c.cost)], ["initial guess", e(c.initial_method)],
            ["initial cost", num(c.initial_cost, 4)],
            ["final cost", num(c.final_cost, 4)], ["iterations", e(c.iterations)],
            ["reprojection RMS px", num(res.rms_px, 4)],
            ["corner noise px (a posteriori)", num(res.corner_sigma_px, 4)],
            ["robot sigma mm / deg", "poses taken as exact" if robot is None else
             f"{num(robot.translation_mm, 4)} / {num(robot.rotation_deg, 4)}"],
            ["max rotation between poses deg", num(obs and obs.max_rotation_deg, 1)],
            ["rotation axis spread deg", num(obs and obs.axis_spread_deg, 1)],
            ["condition number", e(obs and obs.condition_number)],
            ["weakly determined", (f"<span class='warntext'>{e(', '.join(s.weak_parameters))}"
                                   "</span>") if s.weak_parameters else "none"]]
    rows += [["note", e(n)] for n in (obs.notes if obs is not None else ())]
    half = (len(rows) + 1) // 2
    pairs = [a + b for a, b in zip(rows[:half], rows[half:] + [["", ""]])]
    out = table(["solver", "value", "", "value"], pairs, left=(0, 1, 2, 3))
    cv = cal.cross_validation
    if cv is not None:
        ratio = held_out_ratio(cv)
        gap = ratio is not None and ratio >= HELD_OUT_GAP
        out += "<h3>Cross-validation</h3>" + table(
            ["folds", "held-out RMS px", "held-out RMS mm", "in-sample RMS px",
             "held-out / in-sample", "per fold held-out px", "failed folds"],
            [[e(cv.folds), num(cv.held_out_rms_px, 4), num(cv.held_out_rms_mm, 4),
              num(cv.in_sample_rms_px, 4),
              f"<span class='warntext'>{num(ratio, 2)} (&ge; {HELD_OUT_GAP:g})</span>" if gap
              else num(ratio, 2),
              e(", ".join(f"{v:.4f}" for v in cv.per_fold_held_out_rms_px)),
              e("; ".join(cv.failed_folds) or "none")]])
        out += f"<p class='sub'>{e(cv.measures)}</p>"
    return out


STATUS_CLASS = {"used": "used", "rejected": "rejected", "not detected": "notdet",
                "not in solve": "notdet"}


def _frames_table(data) -> str:
    rows, classes = [], []
    for k, f in enumerate(data.frames, 1):
        corr = f.correction
        n_bad = int(f.rejected_mask.sum()) if f.rejected_mask.size else 0
        gap = f.held_out_px is not None and f.rms_file_px and \
            f.held_out_px >= HELD_OUT_GAP * f.rms_file_px
        held = num(f.held_out_px, 4)
        classes.append("warnrow" if f.status == "rejected" else "")
        rows.append([
            str(k), f"<a href='#overlay-{e(f.frame_id)}'>{e(f.frame_id)}</a>",
            e(f.image_name) if f.image_name else "&ndash;",
            f"<span class='{STATUS_CLASS.get(f.status, '')}'>{e(f.status)}</span>",
            f"{len(f.detected_px)}" + (f" ({n_bad} rejected)" if n_bad else ""),
            num(f.rms_file_px, 4), num(f.rms_reported_px, 4), num(f.max_reported_px, 4),
            f"<span class='warntext'>{held}</span>" if gap else held,
            f"{np.linalg.norm(corr[0]):.4f} / {np.linalg.norm(corr[1]):.5f}" if corr
            else "&ndash;", num(f.depth_m, 3), num(f.tilt_deg[2], 1), e(f.reason)])
    return table(["#", "frame", "original image", "status", "corners", "RMS px (solve)",
                  "RMS px (reported pose)", "max px (reported pose)",
                  "held-out RMS px (cross-val.)", "pose correction mm / deg", "depth m",
                  "tilt to line of sight deg", "reason"], rows, left=(1, 2, 3, 4, 12),
                 cls="frames", row_classes=classes)


def _validation(data, figures) -> str:
    v = data.validation
    if v is None:
        return ("<p>No validation session was given or found (looked for <code>validation/"
                "</code> inside and beside the session). Pass <code>--validation "
                "SESSION</code>, or capture fresh poses with <code>armcal validate --live</code>."
                "</p>")
    rep = v.report
    verdict = "<span class='pass'>PASS</span>" if rep.passed else "<span class='fail'>FAIL</span>"
    reasons = "" if rep.passed else ": " + e("; ".join(rep.failures))
    out = (f"<p>{verdict}{reasons} &mdash; {len(rep.frames)} frames of <code>{e(v.path)}</code> "
           "that the solve did not use, predicted from their reported robot poses; "
           "thresholds are <code>armcal validate</code>'s defaults.</p>")
    rows = [[e(k), num(getattr(rep, k), 4), num(rep.thresholds.get(k), 3),
             ("<span class='fail'>exceeded</span>" if k in rep.thresholds and not
              getattr(rep, k) <= rep.thresholds[k] else "ok" if k in rep.thresholds else "")]
            for k in ("rms_mm", "p95_mm", "max_mm", "rms_px", "p95_px", "max_px")]
    out += table(["metric", "value", "threshold", ""], rows)
    out += table(["frame", "corners", "RMS px", "max px", "RMS mm", "max mm", "depth m"],
                 [[f"<a href='#validation-{e(f.frame_id)}'>{e(f.frame_id)}</a>",
                   str(f.n_corners), num(f.rms_px, 4), num(f.max_px, 4), num(f.rms_mm, 4),
                   num(f.max_mm, 4), num(f.depth_m, 3)] for f in rep.frames])
    for m in v.missing:
        out += f"<div class='warn'>frame {e(m)}: board not found, not validated</div>"
    if "validation_bars" in figures:
        out += figure(figures["validation_bars"], "Per-frame RMS error at the board (mm), max "
                      "as dots; dashed lines: thresholds.", "validation error per frame",
                      figures["sizes"].get(figures["validation_bars"]))
    mag = figures.get("validation:magnification", 1)
    out += ("<p class='sub'>Overlays of the validation frames (legend as under Overlays below; "
            f"residuals magnified &times;{mag:g}).</p>")
    out += _gallery(v.frames, figures, "validation")
    return out


def _gallery(frames, figures, prefix: str) -> str:
    items = []
    for f in frames:
        src = figures.get(f"{prefix}:{f.frame_id}")
        if src:
            name = f.image_name
            items.append(f"<div id='{e(prefix)}-{e(f.frame_id)}'>" + figure(
                src, f"{e(f.frame_id)}{' ' + e(name) if name else ''} ({e(f.status)})"
                f"{': ' + e(f.reason) if f.reason else ''}",
                f"overlay of frame {f.frame_id}", link=True) + "</div>")
    return "<div class='gallery'>" + "".join(items) + "</div>"


def render(data, figures: dict) -> str:
    """The page. ``figures``: figure key -> PNG file name relative to the page, and ``sizes``:
    file name -> (width, height) px."""
    cal, session = data.calibration, data.session
    inputs = cal.inputs
    sizes = figures.get("sizes") or {}

    def fig(key: str, caption: str, alt: str) -> str:
        return figure(figures[key], caption, alt, sizes.get(figures[key]))

    sketches = "".join(fig(k, f"Frame {e(k.split(':', 1)[1])}: base, camera, tool and board "
                              "frames in the base frame.", f"sketch {k}")
                       for k in figures if k.startswith("sketch:"))
    mag = figures.get("overlay:magnification", 1)
    notes = "".join(f"<div class='warn'>{e(n)}</div>" for n in data.notes)
    cover = f"{data.coverage * 100:.0f} %" if data.coverage is not None else "&ndash;"
    inputs_rows = [[e(k), f"<code>{e(v)}</code>"] for k, v in inputs.items()]
    body = f"""
<h1>armcal calibration report</h1>
<div class='sub'>session <code>{e(session.path)}</code> ({e(session.header.setup)},
{len(session.frames)} frames, id {e(session.header.session_id)}); calibration
<code>{e(cal.path)}</code></div>
{banner(data, e)}{notes}{cards(data, e, num)}
<h2>Result</h2>{_transforms(data)}
<h2>Square size and camera intrinsics</h2>{_square_and_intrinsics(data)}
<h2>Solver and cross-validation</h2>{_solver(data)}
<h2>Frames</h2>
<p class='sub'><b>RMS px (solve)</b>: the file's per-frame residual, with the robot pose
correction the solve estimated for the frame. <b>RMS px (reported pose)</b>: predicted from the
calibration and the recorded robot pose alone, as a new frame would be. <b>Held-out</b>: the
frame predicted by the cross-validation fold that left it out.</p>
{_frames_table(data)}
<h2>Residuals</h2>
{fig('residual_bars', 'Per-frame RMS, bars coloured by status; black dots: the frame&#x27;s '
     'error when held out of the solve (cross-validation).', 'residual bars')}
<div class='row'>
{fig('residual_scatter', 'Residual vector of every used corner (predicted minus detected, '
     'px, with the solve&#x27;s pose corrections).', 'residual scatter')}
{fig('residual_field', 'The same residuals at their image positions, magnified. A pattern '
     '(swirl, radial) rather than noise points at a model error.', 'residual field')}
</div>
<h2>Image coverage</h2>
{fig('coverage', f'Detected corners of every frame per 40 px cell; {cover} of the cells hold '
     'a corner. Uncovered (dark) areas leave the distortion there unconstrained.',
     'coverage heat map')}
<h2>Pose distribution</h2>
{fig('poses', 'Tool, board and camera positions in the robot base frame (mm); numbers are '
     'frame indices.', 'pose views')}
<div class='row'>
{fig('tilts', 'Board tilt seen from the camera, per frame (deg). A spread over both axes '
     'constrains the focal length and the rotation.', 'tilt scatter')}
{sketches}
</div>
<h2>Validation on fresh poses</h2>{_validation(data, figures)}
<h2>Overlays</h2>
<p class='sub'>Each frame cropped to the board (inset: the whole frame). Green circles: detected
corners; magenta crosses: predicted from the calibration and the reported robot pose; orange:
corners the solve rejected; yellow: residual (predicted &minus; detected) magnified
&times;{e(f'{mag:g}')} (less on frames with large errors: each image states its factor);
arrows: the predicted board axes (x red, y green, z blue, 3 squares
long). Click an image for the full-size PNG.</p>
{_gallery(data.frames, figures, 'overlay')}
<h2>Inputs</h2>
{table(['input', 'value'], inputs_rows, left=(0, 1))}
"""
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>armcal report: {e(session.path.name)}</title><style>{CSS}{VERDICT_CSS}</style>"
            f"<script>{SCRIPT}</script></head>\n<body><main>{body}</main></body></html>\n")
