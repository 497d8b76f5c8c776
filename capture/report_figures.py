"""Figures of the calibration report, drawn with OpenCV primitives into BGR uint8 images.

No plotting library: a small :class:`Axes` maps data to pixels and draws ticks, grid and labels.
Every function returns a new (H, W, 3) uint8 image; none writes files. Units are in each
argument's name or docstring (px, mm, deg, m).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
GRID = (225, 225, 225)
WHITE = (255, 255, 255)
#: Colours (BGR) shared with the HTML legend: used, rejected, not detected, held out.
STATUS_COLOURS = {"used": (180, 110, 30), "rejected": (0, 140, 255),
                  "not detected": (150, 150, 150), "not in solve": (150, 150, 150)}
AXIS_COLOURS = ((0, 0, 230), (0, 170, 0), (230, 60, 0))  # x red, y green, z blue
DETECTED, PREDICTED, REJECTED, ARROW = (0, 210, 0), (255, 0, 255), (0, 140, 255), (0, 230, 255)


def text(img, s: str, org, scale: float = 0.45, colour=INK, thickness: int = 1,
         align: str = "left", valign: str = "baseline") -> None:
    """Draw ``s`` at ``org`` (x, y) px, aligned left/center/right and baseline/middle/top."""
    (w, h), _ = cv2.getTextSize(s, FONT, scale, thickness)
    x, y = float(org[0]), float(org[1])
    x -= {"left": 0, "center": w / 2, "right": w}[align]
    y += {"baseline": 0, "middle": h / 2, "top": h}[valign]
    cv2.putText(img, s, (int(round(x)), int(round(y))), FONT, scale, colour, thickness,
                cv2.LINE_AA)


def vertical_text(img, s: str, centre, scale: float = 0.45, colour=INK) -> None:
    """Draw ``s`` rotated 90 degrees counter-clockwise, centred at ``centre`` (x, y) px."""
    (w, h), base = cv2.getTextSize(s, FONT, scale, 1)
    patch = np.full((h + base + 4, w + 4, 3), 255, np.uint8)
    cv2.putText(patch, s, (2, h + 2), FONT, scale, colour, 1, cv2.LINE_AA)
    patch = cv2.rotate(patch, cv2.ROTATE_90_COUNTERCLOCKWISE)
    ph, pw = patch.shape[:2]
    x0, y0 = int(centre[0] - pw / 2), int(centre[1] - ph / 2)
    x1, y1 = max(x0, 0), max(y0, 0)
    x2, y2 = min(x0 + pw, img.shape[1]), min(y0 + ph, img.shape[0])
    if x2 > x1 and y2 > y1:
        region = img[y1:y2, x1:x2]
        np.minimum(region, patch[y1 - y0:y2 - y0, x1 - x0:x2 - x0], out=region)


def nice_ticks(lo: float, hi: float, target: int = 6) -> tuple[np.ndarray, int]:
    """Round tick values covering [lo, hi] and the decimals to print them with."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        lo, hi = (lo - 1, lo + 1) if math.isfinite(lo) else (0.0, 1.0)
    raw = (hi - lo) / max(target, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    ticks = np.arange(math.ceil(lo / step - 1e-9) * step, hi + step * 1e-6, step)
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9)))
    if abs(round(step * 10 ** decimals) - step * 10 ** decimals) > 1e-6:
        decimals += 1
    return ticks, decimals


def padded(lo: float, hi: float, frac: float = 0.06) -> tuple[float, float]:
    """[lo, hi] widened by ``frac`` of the span (or by 1 when the span is zero)."""
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - frac * span, hi + frac * span


class Axes:
    """A rectangle of a canvas with data limits. ``flip_y``: y grows downward (image coords)."""

    def __init__(self, img, box, xlim, ylim, *, equal: bool = False, flip_y: bool = False):
        self.img, self.box, self.flip_y = img, tuple(int(v) for v in box), flip_y
        (x0, y0, x1, y1), (a, b), (c, d) = self.box, xlim, ylim
        if equal:  # widen one range so one data unit is as many pixels on both axes
            sx, sy = (x1 - x0) / (b - a), (y1 - y0) / (d - c)
            if sx > sy:
                half = (x1 - x0) / sy / 2
                a, b = (a + b) / 2 - half, (a + b) / 2 + half
            else:
                half = (y1 - y0) / sx / 2
                c, d = (c + d) / 2 - half, (c + d) / 2 + half
        self.xlim, self.ylim = (float(a), float(b)), (float(c), float(d))

    def px(self, x, y) -> np.ndarray:
        """(N, 2) float pixel positions of data points."""
        (x0, y0, x1, y1), (a, b), (c, d) = self.box, self.xlim, self.ylim
        u = x0 + (np.asarray(x, float) - a) / (b - a) * (x1 - x0)
        fy = (np.asarray(y, float) - c) / (d - c)
        v = y0 + fy * (y1 - y0) if self.flip_y else y1 - fy * (y1 - y0)
        return np.stack([np.atleast_1d(u), np.atleast_1d(v)], axis=1)

    def pt(self, x, y) -> tuple[int, int]:
        u, v = self.px(x, y)[0]
        return int(round(u)), int(round(v))

    def frame(self, title: str = "", xlabel: str = "", ylabel: str = "", xticks: bool = True,
              grid: bool = True) -> None:
        """Grid, tick labels, border, title and axis labels."""
        x0, y0, x1, y1 = self.box
        ticks, nd = nice_ticks(*self.ylim)
        for t in ticks:
            v = self.pt(self.xlim[0], t)[1]
            if grid:
                cv2.line(self.img, (x0, v), (x1, v), GRID, 1)
            text(self.img, f"{t:.{nd}f}", (x0 - 6, v), 0.4, align="right", valign="middle")
        if xticks:
            ticks, nd = nice_ticks(*self.xlim)
            for t in ticks:
                u = self.pt(t, self.ylim[0])[0]
                if grid:
                    cv2.line(self.img, (u, y0), (u, y1), GRID, 1)
                text(self.img, f"{t:.{nd}f}", (u, y1 + 8), 0.4, align="center", valign="top")
        cv2.rectangle(self.img, (x0, y0), (x1, y1), INK, 1)
        if title:
            text(self.img, title, ((x0 + x1) / 2, y0 - 10), 0.55, align="center")
        if xlabel:
            text(self.img, xlabel, ((x0 + x1) / 2, y1 + 42), 0.45, align="center")
        if ylabel:
            vertical_text(self.img, ylabel, (x0 - 58, (y0 + y1) / 2))


def canvas(width: int, height: int) -> np.ndarray:
    return np.full((height, width, 3), 255, np.uint8)


def legend(img, items, org, scale: float = 0.42) -> None:
    """A row of (colour, label) swatches starting at ``org`` (x, y) px."""
    x, y = org
    for colour, label in items:
        cv2.rectangle(img, (x, y - 9), (x + 14, y + 3), colour, -1)
        text(img, label, (x + 19, y + 2), scale)
        x += 34 + cv2.getTextSize(label, FONT, scale, 1)[0][0]


def bar_chart(labels, values, colours, *, title: str, ylabel: str, markers=(), hlines=(),
              legend_items=(), width: int = 1000, height: int = 440) -> np.ndarray:
    """Vertical bars (``values``; NaN: no bar, an "n/a" mark) with optional point ``markers``
    ``[(values, colour, name)]`` and horizontal ``hlines`` ``[(value, colour, name)]``."""
    img = canvas(width, height)
    vals = np.asarray(values, float)
    tops = [v for v in vals if np.isfinite(v)] + [m for vs, _, _ in markers for m in vs
                                                   if m is not None and np.isfinite(m)]
    tops += [v for v, _, _ in hlines]
    top = max(tops) * 1.12 if tops and max(tops) > 0 else 1.0
    n = max(len(vals), 1)
    ax = Axes(img, (80, 50, width - 20, height - 95), (0, n), (0, top))
    ax.frame(title, "", ylabel, xticks=False)
    slot = (ax.box[2] - ax.box[0]) / n
    every = max(1, int(math.ceil(14 / slot)))
    for i, (label, v, colour) in enumerate(zip(labels, vals, colours)):
        if np.isfinite(v):
            (u0, v0), (u1, v1) = ax.pt(i + 0.15, v), ax.pt(i + 0.85, 0)
            cv2.rectangle(img, (u0, v0), (u1, v1), colour, -1)
        else:
            text(img, "n/a", ax.pt(i + 0.5, top * 0.03), 0.33, (120, 120, 120), align="center")
        if i % every == 0:
            u = ax.pt(i + 0.5, 0)[0]
            vertical_text(img, str(label), (u, ax.box[3] + 8 + 4 * len(str(label))), 0.38)
    for vs, colour, _ in markers:
        for i, m in enumerate(vs):
            if m is not None and np.isfinite(m):
                cv2.circle(img, ax.pt(i + 0.5, m), 4, colour, -1, cv2.LINE_AA)
    for value, colour, name in hlines:
        v = ax.pt(0, value)[1]
        for u in range(ax.box[0], ax.box[2], 12):
            cv2.line(img, (u, v), (min(u + 7, ax.box[2]), v), colour, 2)
        text(img, f"{name} {value:.3g}", (ax.box[2] - 4, v - 5), 0.4, colour, align="right")
    legend(img, list(legend_items), (ax.box[0], height - 12))
    return img


def residual_scatter(d_px: np.ndarray, *, width: int = 520, height: int = 520) -> np.ndarray:
    """Scatter of (N, 2) corner residual vectors (predicted - detected, px), RMS circle."""
    img = canvas(width, height)
    d = np.asarray(d_px, float).reshape(-1, 2)
    d = d[np.all(np.isfinite(d), axis=1)]
    r = float(np.abs(d).max()) * 1.1 if d.size else 1.0
    ax = Axes(img, (80, 50, width - 25, height - 70), (-r, r), (-r, r), equal=True, flip_y=True)
    ax.frame(f"corner residuals ({len(d)} corners)", "du px (right)", "dv px (down)")
    centre = ax.pt(0, 0)
    cv2.line(img, (ax.box[0], centre[1]), (ax.box[2], centre[1]), (170, 170, 170), 1)
    cv2.line(img, (centre[0], ax.box[1]), (centre[0], ax.box[3]), (170, 170, 170), 1)
    for u, v in ax.px(d[:, 0], d[:, 1]):
        cv2.circle(img, (int(round(u)), int(round(v))), 2, STATUS_COLOURS["used"], -1,
                   cv2.LINE_AA)
    if d.size:
        rms = float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))
        radius = int(round(ax.pt(rms, 0)[0] - centre[0]))
        cv2.circle(img, centre, max(radius, 1), (0, 0, 220), 1, cv2.LINE_AA)
        text(img, f"red circle: RMS {rms:.4f} px", (ax.box[0] + 6, ax.box[1] + 18), 0.42,
             (0, 0, 220))
    return img


def residual_field(size, points_px, d_px, *, width: int = 760) -> tuple[np.ndarray, float]:
    """Residual vectors (N, 2 px) drawn magnified at their image positions (N, 2 px) over an
    image of ``size`` (w, h). Returns the figure and the magnification used."""
    w, h = size
    scale = (width - 110) / w
    img = canvas(width, int(h * scale) + 110)
    ax = Axes(img, (80, 45, 80 + int(w * scale), 45 + int(h * scale)), (0, w), (0, h),
              flip_y=True)
    ax.frame("residual vectors over the image", "u px", "v px")
    p = np.asarray(points_px, float).reshape(-1, 2)
    d = np.asarray(d_px, float).reshape(-1, 2)
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(d), axis=1)
    p, d = p[ok], d[ok]
    mag = magnification(d, target_px=12 / scale)
    for (u, v), (du, dv) in zip(ax.px(p[:, 0], p[:, 1]), d * mag * scale):
        a = (int(round(u)), int(round(v)))
        cv2.arrowedLine(img, a, (int(round(u + du)), int(round(v + dv))), (0, 0, 200), 1,
                        cv2.LINE_AA, tipLength=0.25)
    text(img, f"arrows: predicted - detected, magnified x{mag:g}", (ax.box[0], img.shape[0] - 12),
         0.42)
    return img, mag


def magnification(d_px: np.ndarray, target_px: float = 12.0) -> float:
    """A 1-2-5 factor that draws the RMS residual (``d_px`` (N, 2) px) ``target_px`` long."""
    d = np.asarray(d_px, float).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(d ** 2, axis=1)))) if d.size else 0.0
    if not rms > 0:
        return 1.0
    raw = target_px / rms
    mag = 10 ** math.floor(math.log10(raw))
    return float(max(m * mag for m in (1, 2, 5) if m * mag <= raw))


def coverage_map(size, corner_sets, *, cell_px: int = 40, width: int = 760
                 ) -> tuple[np.ndarray, float]:
    """Heat map of detected corners per ``cell_px`` cell over an image of ``size`` (w, h),
    with each frame's board outline. Returns the figure and the fraction of cells covered."""
    w, h = size
    nx, ny = max(1, int(math.ceil(w / cell_px))), max(1, int(math.ceil(h / cell_px)))
    counts = np.zeros((ny, nx))
    for pts in corner_sets:
        p = np.asarray(pts, float).reshape(-1, 2)
        i = np.clip((p[:, 0] + 0.5) // cell_px, 0, nx - 1).astype(int)
        j = np.clip((p[:, 1] + 0.5) // cell_px, 0, ny - 1).astype(int)
        np.add.at(counts, (j, i), 1)
    scale = (width - 190) / w
    img = canvas(width, int(h * scale) + 110)
    box = (80, 45, 80 + int(w * scale), 45 + int(h * scale))
    top = max(counts.max(), 1.0)
    norm = (np.sqrt(counts / top) * 255).astype(np.uint8)
    heat = cv2.applyColorMap(norm, cv2.COLORMAP_VIRIDIS)
    heat[counts == 0] = (55, 45, 45)
    heat = cv2.resize(heat, (box[2] - box[0], box[3] - box[1]), interpolation=cv2.INTER_NEAREST)
    img[box[1]:box[3], box[0]:box[2]] = heat
    ax = Axes(img, box, (0, w), (0, h), flip_y=True)
    for pts in corner_sets:
        p = np.asarray(pts, float).reshape(-1, 2)
        if len(p) >= 3:
            hull = cv2.convexHull(ax.px(p[:, 0], p[:, 1]).astype(np.float32)).astype(np.int32)
            cv2.polylines(img, [hull], True, (235, 235, 235), 1, cv2.LINE_AA)
    ax.frame(f"corners per {cell_px} px cell, {len(corner_sets)} frames", "u px", "v px",
             grid=False)
    bx = box[2] + 30
    for k in range(box[3] - box[1]):
        level = int(round(255 * (1 - k / (box[3] - box[1] - 1))))
        colour = cv2.applyColorMap(np.uint8([[level]]), cv2.COLORMAP_VIRIDIS)[0, 0]
        cv2.line(img, (bx, box[1] + k), (bx + 16, box[1] + k), tuple(int(c) for c in colour), 1)
    cv2.rectangle(img, (bx, box[1]), (bx + 16, box[3]), INK, 1)
    for frac in (0.0, 0.25, 0.5, 1.0):
        v = box[3] - np.sqrt(frac) * (box[3] - box[1])
        text(img, f"{frac * top:.0f}", (bx + 22, v), 0.4, valign="middle")
    text(img, "corners", (bx - 4, box[1] - 10), 0.4)
    covered = float(np.mean(counts > 0))
    text(img, f"{covered * 100:.0f} % of cells hold a corner; outlines: each frame's board",
         (box[0], img.shape[0] - 12), 0.42)
    return img, covered


def overlay(image: np.ndarray, detected_px, predicted_px, *, rejected=None, axes_px=None,
            label: str = "", magnify: float = 1.0, max_width: int = 960) -> np.ndarray:
    """A frame with detected corners (green circles), predicted ones (magenta crosses),
    corners the solve rejected (orange), magnified residual arrows (yellow) and the predicted
    board axes ``axes_px`` ((4, 2) px: origin, x, y, z ends). Scaled to ``max_width``."""
    img = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    f = min(1.0, max_width / img.shape[1])
    img = cv2.resize(img, None, fx=f, fy=f, interpolation=cv2.INTER_AREA) if f < 1 else img.copy()
    img = (img.astype(np.float32) * 0.8).astype(np.uint8)  # dim so the marks stand out

    def q(p):  # sub-pixel drawing with shift=4
        return tuple(int(round(c * f * 16 + (f * 8 - 8))) for c in p)

    det = np.asarray(detected_px, float).reshape(-1, 2)
    pred = np.asarray(predicted_px, float).reshape(-1, 2) if predicted_px is not None else None
    bad = np.zeros(len(det), bool) if rejected is None else np.asarray(rejected, bool)
    for k, p in enumerate(det):
        cv2.circle(img, q(p), 5 * 16, REJECTED if bad[k] else DETECTED, 1, cv2.LINE_AA, 4)
    if pred is not None:
        for k, p in enumerate(pred):
            if not np.all(np.isfinite(p)):
                continue
            c = q(p)
            cv2.drawMarker(img, (c[0] >> 4, c[1] >> 4), PREDICTED, cv2.MARKER_CROSS, 7, 1)
            if k < len(det):
                tip = det[k] + (p - det[k]) * magnify
                cv2.line(img, q(det[k]), q(tip), ARROW, 1, cv2.LINE_AA, 4)
    if axes_px is not None and np.all(np.isfinite(axes_px)):
        o = q(axes_px[0])
        for end, colour, name in zip(axes_px[1:], AXIS_COLOURS, "xyz"):
            cv2.arrowedLine(img, o, q(end), colour, 2, cv2.LINE_AA, 4, 0.12)
            text(img, name, ((end[0] * f) + 4, (end[1] * f) - 4), 0.55, colour, 2)
    cv2.rectangle(img, (0, 0), (img.shape[1], 28), (30, 30, 30), -1)
    text(img, label, (8, 19), 0.5, WHITE)
    cv2.rectangle(img, (0, img.shape[0] - 24), (img.shape[1], img.shape[0]), (30, 30, 30), -1)
    x, y = 8, img.shape[0] - 8
    for colour, name in ((DETECTED, "detected"), (PREDICTED, "predicted"),
                         (REJECTED, "rejected by solve"), (ARROW, f"residual x{magnify:g}")):
        cv2.rectangle(img, (x, y - 10), (x + 12, y + 1), colour, -1)
        text(img, name, (x + 17, y), 0.42, WHITE)
        x += 40 + cv2.getTextSize(name, FONT, 0.42, 1)[0][0]
    return img
