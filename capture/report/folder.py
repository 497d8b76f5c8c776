"""``armcal report``'s folder: every figure of a report's data as a PNG, and the page::

    REPORT/index.html     inline CSS, no external resources; images by relative path
    REPORT/*.png          every figure, also usable on its own

The data come gathered (:func:`armcal.capture.workflows.report_data.gather`): nothing here loads
a session, detects or validates; :func:`write_report` draws and writes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armcal.capture.report import figures as figs
from armcal.capture.report import poses as poses
from armcal.capture.report.html import render
from armcal.capture.store.atomic import write_atomic, write_text_atomic
from armcal.capture.store.session import encode_png
from armcal.capture.workflows.report_data import FrameInfo, ReportData
from armcal.core.frames import Setup
from armcal.solver import project_board

#: Frames drawn in the 3-D sketch of the camera, tool and board frames.
N_SKETCHES = 3


class _PngWriter:
    """Writes PNGs into ``folder`` and remembers each one's (width, height) px by file name."""

    def __init__(self, folder: Path):
        self.folder, self.sizes = folder, {}

    def __call__(self, name: str, image: np.ndarray) -> str:
        write_atomic(self.folder / name, encode_png(image))
        (self.folder / name).chmod(0o644)  # readable by a web server, like index.html
        self.sizes[name] = (int(image.shape[1]), int(image.shape[0]))
        return name


def write_figures(data: ReportData, out_dir: Path) -> dict:
    """Write every PNG; returns {figure key: file name} (overlays under ``overlay:<id>``) and,
    under ``"sizes"``, {file name: (width, height) px}."""
    png = _PngWriter(out_dir)
    out: dict = {"sizes": png.sizes}
    frames = data.frames
    used = [f for f in frames if f.status == "used" and f.solve_px is not None]
    res = [(f.solve_px - f.detected_px)[~f.rejected_mask] for f in used]
    pts = [f.detected_px[~f.rejected_mask] for f in used]
    d_all = np.concatenate(res) if res else np.zeros((0, 2))
    total_rms = data.calibration.residuals.rms_px
    bars = figs.bar_chart(
        [f.frame_id for f in frames],
        [f.rms_file_px if f.status == "used" and f.rms_file_px is not None else
         (f.rms_reported_px if f.rms_reported_px is not None else np.nan) for f in frames],
        [figs.STATUS_COLOURS.get(f.status, figs.INK) for f in frames],
        title="per-frame RMS reprojection error", ylabel="RMS px",
        markers=[([f.held_out_px for f in frames], (30, 30, 30), "held out")],
        hlines=[(float(total_rms), (0, 0, 200), "")] if total_rms else [],
        legend_items=[(figs.STATUS_COLOURS["used"], "used (RMS in the solve)"),
                      (figs.STATUS_COLOURS["rejected"], "rejected (from the reported pose)"),
                      ((30, 30, 30), "dot: held-out RMS (cross-validation)")]
        + ([((0, 0, 200), f"dashed: overall RMS {float(total_rms):.4f} px")] if total_rms
           else []))
    out["residual_bars"] = png("residual_bars.png", bars)
    out["residual_scatter"] = png("residual_scatter.png", figs.residual_scatter(d_all))
    field_img, _ = figs.residual_field(data.image_size, np.concatenate(pts) if pts else d_all,
                                       d_all)
    out["residual_field"] = png("residual_field.png", field_img)
    cover, data.coverage = figs.coverage_map(
        data.image_size, [f.detected_px for f in frames if len(f.detected_px)])
    out["coverage"] = png("coverage.png", cover)
    _pose_figures(data, png, out)
    _overlays(data, frames, png, out, "overlay")
    if data.validation is not None and data.validation.report is not None:
        rep = data.validation.report
        vbars = figs.bar_chart(
            [f.frame_id for f in rep.frames], [f.rms_mm for f in rep.frames],
            [figs.STATUS_COLOURS["used"]] * len(rep.frames),
            title="validation: per-frame error at the board", ylabel="mm",
            markers=[([f.max_mm for f in rep.frames], (30, 30, 30), "max")],
            hlines=[(rep.thresholds[k], c, f"limit {k}") for k, c in
                    (("rms_mm", (0, 0, 200)), ("p95_mm", (0, 120, 230))) if k in rep.thresholds],
            legend_items=[(figs.STATUS_COLOURS["used"], "RMS mm"), ((30, 30, 30), "dot: max mm")])
        out["validation_bars"] = png("validation_bars.png", vbars)
        _overlays(data, data.validation.frames, png, out, "validation")
    return out


def _pose_figures(data: ReportData, png: _PngWriter, out: dict) -> None:
    X, Y = data.model.T_mount_camera, data.model.T_mount_board
    eye_to_hand = data.model.setup == Setup.EYE_TO_HAND
    frames = data.frames
    tcp = [f.T_base_tcp for f in frames]
    board_poses = [T @ Y for T in tcp] if eye_to_hand else [Y]
    cams = [X] if eye_to_hand else [T @ X for T in tcp]
    views = poses.pose_views([f.frame_id for f in frames], [f.status for f in frames], tcp,
                             board_poses, cams)
    out["poses"] = png("poses.png", views)
    tilt = poses.tilt_scatter([f.frame_id for f in frames], [f.status for f in frames],
                              [f.tilt_deg[:2] for f in frames])
    out["tilts"] = png("tilts.png", tilt)
    used = [k for k, f in enumerate(frames) if f.status == "used"] or list(range(len(frames)))
    picks = sorted({used[int(round(i))] for i in np.linspace(0, len(used) - 1, N_SKETCHES)})
    cols, rows = data.session.header.board.inner_corners
    size = ((cols - 1) * data.model.square_size, (rows - 1) * data.model.square_size)
    for k in picks:
        f = frames[k]
        T_cam = X if eye_to_hand else f.T_base_tcp @ X
        T_board = f.T_base_tcp @ Y if eye_to_hand else Y
        img = poses.scene_sketch(T_cam, f.T_base_tcp, T_board, size, data.model.intrinsics,
                                 title=f"frame {f.frame_id}: frames in the base frame")
        out[f"sketch:{f.frame_id}"] = png(f"sketch_{f.frame_id}.png", img)


def _overlays(data: ReportData, frames: list[FrameInfo], png: _PngWriter, out: dict,
              prefix: str) -> None:
    d = [f.predicted_px[: len(f.detected_px)] - f.detected_px for f in frames
         if len(f.detected_px) and f.status in ("used", "validation")]
    mag = figs.magnification(np.concatenate(d) if d else np.zeros((0, 2)), 15.0)
    s = data.model.square_size
    axis_pts = np.array([[0, 0, 0], [3 * s, 0, 0], [0, 3 * s, 0], [0, 0, 3 * s]], float)
    session = data.session if prefix == "overlay" else data.validation.session
    records = {r.id: r for r in session.frames}
    for f in frames:
        axes_px = project_board(data.model.T_camera_board(f.T_base_tcp), axis_pts,
                                data.model.intrinsics)
        rms = f"RMS {f.rms_reported_px:.3f} px from the reported pose" \
            if f.rms_reported_px is not None else f"board not found: {f.reason}"
        own = figs.magnification(f.predicted_px[: len(f.detected_px)] - f.detected_px, 40.0)
        name = f.image_name
        img = figs.overlay(session.read_image(records[f.frame_id]), f.detected_px,
                           f.predicted_px, rejected=f.rejected_mask, axes_px=axes_px,
                           label=f"{f.frame_id}{' ' + name if name else ''} ({f.status}): {rms}",
                           magnify=max(1.0, min(mag, own)))
        out[f"{prefix}:{f.frame_id}"] = png(f"{prefix}_{f.frame_id}.png", img)
    out[f"{prefix}:magnification"] = mag


def write_report(data: ReportData, out_dir: Path | None = None) -> Path:
    """Write the report folder of ``data`` (default ``SESSION/report``); returns the path of
    index.html."""
    folder = Path(out_dir) if out_dir is not None else data.session.path / "report"
    folder.mkdir(parents=True, exist_ok=True)
    figures = write_figures(data, folder)
    index = folder / "index.html"
    write_text_atomic(index, render(data, figures))
    index.chmod(0o644)
    return index
