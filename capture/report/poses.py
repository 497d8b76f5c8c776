"""Pose figures of the calibration report: top/side views of the poses in the base frame, board
tilt relative to the camera, and a 3-D sketch of the base, camera, tool and board frames.

Inputs are (4, 4) transforms in metres (``T_a_b``, docs/design.md); the figures print mm and deg.
Each function returns a new BGR uint8 image.
"""

from __future__ import annotations

import cv2
import numpy as np

from armcal.capture.report.figures import (
    AXIS_COLOURS,
    INK,
    STATUS_COLOURS,
    Axes,
    canvas,
    legend,
    padded,
    text,
)
from armcal.solver import Intrinsics

CAMERA_COLOUR = (0, 0, 210)
BOARD_COLOUR = (120, 160, 60)


def _frame_number(frame_id: str) -> str:
    digits = "".join(c for c in frame_id if c.isdigit())
    return str(int(digits)) if digits else frame_id


def pose_views(frame_ids, status, T_base_tcp, T_base_board, T_base_camera, *,
               width: int = 1200, height: int = 470) -> np.ndarray:
    """Top (x-y) and side (x-z, y-z) views in the base frame, mm: tool positions coloured by
    frame status, board origins (small green dots), camera position(s) with the optical axis,
    robot base at the origin. ``T_*`` are lists of (4, 4) (one camera for eye-to-hand)."""
    img = canvas(width, height)
    tcp = np.array([T[:3, 3] for T in T_base_tcp]).reshape(-1, 3) * 1000
    board = np.array([T[:3, 3] for T in T_base_board]).reshape(-1, 3) * 1000
    cams = [np.asarray(T) for T in T_base_camera]
    cam = np.array([T[:3, 3] for T in cams]).reshape(-1, 3) * 1000
    allp = np.concatenate([tcp, board, cam, np.zeros((1, 3))])
    span = float(np.ptp(allp, axis=0).max()) or 1.0
    panel_w = (width - 40) // 3
    label_all = len(frame_ids) <= 40
    for k, (i, j, name) in enumerate(((0, 1, "top view (x-y)"), (0, 2, "side view (x-z)"),
                                      (1, 2, "side view (y-z)"))):
        x0 = 20 + k * panel_w + 62
        box = (x0, 45, x0 + panel_w - 80, height - 90)
        ax = Axes(img, box, padded(allp[:, i].min(), allp[:, i].max(), 0.1),
                  padded(allp[:, j].min(), allp[:, j].max(), 0.1), equal=True)
        ax.frame(name, f"{'xyz'[i]} mm", f"{'xyz'[j]} mm")
        bx, by = ax.pt(0, 0)
        cv2_rect(img, (bx - 5, by - 5), (bx + 5, by + 5), INK)
        text(img, "base", (bx + 8, by + 14), 0.4)
        for p in board:
            circle(img, ax.pt(p[i], p[j]), 2, BOARD_COLOUR)
        for fid, st, p in zip(frame_ids, status, tcp):
            u, v = ax.pt(p[i], p[j])
            circle(img, (u, v), 4, STATUS_COLOURS.get(st, INK))
            if label_all:
                text(img, _frame_number(fid), (u + 5, v - 4), 0.33, (90, 90, 90))
        for T in cams:
            p = T[:3, 3] * 1000
            tip = p + T[:3, 2] * span * 0.25
            a, b = ax.pt(p[i], p[j]), ax.pt(tip[i], tip[j])
            arrow(img, a, b, CAMERA_COLOUR)
            triangle(img, a, CAMERA_COLOUR)
        if len(cams) == 1:
            a = ax.pt(cam[0, i], cam[0, j])
            text(img, "camera", (a[0] + 8, a[1] + 16), 0.42, CAMERA_COLOUR)
    legend(img, [(STATUS_COLOURS["used"], "tool (TCP), used"),
                 (STATUS_COLOURS["rejected"], "tool, rejected"),
                 (STATUS_COLOURS["not detected"], "tool, board not found"),
                 (BOARD_COLOUR, "board origin"),
                 (CAMERA_COLOUR, "camera and its optical axis (z)")], (82, height - 14))
    return img


def tilt_scatter(frame_ids, status, tilts_deg, *, width: int = 560, height: int = 520
                 ) -> np.ndarray:
    """Scatter of per-frame (tilt about camera y, tilt about camera x), deg."""
    img = canvas(width, height)
    t = np.asarray(tilts_deg, float).reshape(-1, 2)
    r = max(float(np.abs(t).max()) * 1.15 if t.size else 0.0, 5.0)
    ax = Axes(img, (80, 50, width - 25, height - 90), (-r, r), (-r, r), equal=True)
    ax.frame("board tilt seen from the camera", "about camera y deg (+: normal to the right)",
             "about camera x deg (+: down)")
    o = ax.pt(0, 0)
    cv2_line(img, (ax.box[0], o[1]), (ax.box[2], o[1]), (170, 170, 170))
    cv2_line(img, (o[0], ax.box[1]), (o[0], ax.box[3]), (170, 170, 170))
    for fid, st, (a, b) in zip(frame_ids, status, t):
        u, v = ax.pt(a, b)
        circle(img, (u, v), 4, STATUS_COLOURS.get(st, INK))
        text(img, _frame_number(fid), (u + 5, v - 4), 0.33, (90, 90, 90))
    legend(img, [(STATUS_COLOURS["used"], "used"), (STATUS_COLOURS["rejected"], "rejected"),
                 (STATUS_COLOURS["not detected"], "not detected (predicted pose)")],
           (82, height - 14))
    return img


def scene_sketch(T_base_camera, T_base_tcp, T_base_board, board_size_m, intrinsics: Intrinsics,
                 *, title: str = "", width: int = 570, height: int = 440,
                 azimuth_deg: float = -50.0, elevation_deg: float = 25.0) -> np.ndarray:
    """Oblique 3-D sketch (orthographic) of the base, camera, tool and board frames of one
    frame, with the camera's viewing pyramid and its line of sight to the board.
    ``board_size_m``: (w, h) of the corner grid in metres. Axes: x red, y green, z blue."""
    img = canvas(width, height)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    view = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0, 0, 1.0], view)
    right /= np.linalg.norm(right)
    up = np.cross(view, right)
    Tc, Tt, Tb = (np.asarray(T, float) for T in (T_base_camera, T_base_tcp, T_base_board))
    bw, bh = board_size_m
    board_pts = [Tb[:3, :3] @ np.array([x, y, 0.0]) + Tb[:3, 3]
                 for x, y in ((0, 0), (bw, 0), (bw, bh), (0, bh))]
    depth = 0.35 * np.linalg.norm(Tb[:3, 3] - Tc[:3, 3])
    K = intrinsics.K
    frustum = []
    for u, v in ((0, 0), (intrinsics.width, 0), (intrinsics.width, intrinsics.height),
                 (0, intrinsics.height)):
        ray = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0]) * depth
        frustum.append(Tc[:3, :3] @ ray + Tc[:3, 3])
    pts3 = np.array([np.zeros(3), Tc[:3, 3], Tt[:3, 3], Tb[:3, 3], *board_pts, *frustum])
    scene = 0.15 * float(np.ptp(pts3, axis=0).max())
    pts3 = np.concatenate([pts3, pts3[:4] + scene])
    flat = np.stack([pts3 @ right, pts3 @ up], axis=1)
    ax = Axes(img, (20, 40, width - 20, height - 30), padded(flat[:, 0].min(), flat[:, 0].max()),
              padded(flat[:, 1].min(), flat[:, 1].max()), equal=True)

    def p2(p):
        return ax.pt(float(p @ right), float(p @ up))

    segments = [(p2(Tc[:3, 3]), p2(Tb[:3, 3]))]
    cv2_line(img, *segments[0], (160, 160, 160))
    cv2.fillPoly(img, [np.array([p2(p) for p in board_pts], np.int32)], (200, 225, 190),
                 cv2.LINE_AA)
    poly(img, [p2(p) for p in board_pts], BOARD_COLOUR)
    corners2 = [p2(p) for p in board_pts]
    segments += list(zip(corners2, corners2[1:] + corners2[:1]))
    for p in frustum:
        cv2_line(img, p2(Tc[:3, 3]), p2(p), (170, 170, 230))
        segments.append((p2(Tc[:3, 3]), p2(p)))
    poly(img, [p2(p) for p in frustum], (170, 170, 230))
    labels = []
    for T, name, length in ((np.eye(4), "base", scene), (Tc, "camera", scene),
                            (Tt, "tcp", scene * 0.6), (Tb, "board", scene * 0.6)):
        o = p2(T[:3, 3])
        for k in range(3):
            end = p2(T[:3, 3] + T[:3, k] * length)
            arrow(img, o, end, AXIS_COLOURS[k], 2)
            segments.append((o, end))
        labels.append((name, o))
    place_labels(img, labels, segments)
    text(img, title, (width / 2, 24), 0.5, align="center")
    text(img, "axes: x red, y green, z blue; orthographic view", (width / 2, height - 10), 0.38,
         (90, 90, 90), align="center")
    return img


LABEL_SCALE = 0.5


def _segment_points(segments, step: float = 3.0) -> np.ndarray:
    pts = []
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(int(np.linalg.norm(b - a) / step), 1)
        pts.append(a + (b - a) * np.linspace(0, 1, n + 1)[:, None])
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def _box_distance(points: np.ndarray, box) -> np.ndarray:
    x0, y0, x1, y1 = box
    dx = np.maximum(np.maximum(x0 - points[:, 0], 0), points[:, 0] - x1)
    dy = np.maximum(np.maximum(y0 - points[:, 1], 0), points[:, 1] - y1)
    return np.hypot(dx, dy)


def label_boxes(img_shape, labels, segments, scale: float = LABEL_SCALE) -> list[tuple]:
    """(name, origin, box (x0, y0, x1, y1)) per label: each placed near its frame's origin where
    it keeps clear of every drawn line (``segments``: pairs of px points) and of the labels
    placed before it, inside the image; the nearest spot with 5 px of clearance wins, else the
    clearest spot found."""
    height, width = img_shape[:2]
    obstacles = _segment_points(segments)
    placed: list[tuple] = []
    for name, origin in labels:
        (w, h), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        best, best_score = None, -np.inf
        for radius in (14, 24, 36, 52, 72, 96):
            for angle in np.radians(np.arange(0, 360, 30) + 15):
                cx, cy = origin[0] + radius * np.cos(angle), origin[1] - radius * np.sin(angle)
                box = (cx - w / 2 - 3, cy - h / 2 - 3, cx + w / 2 + 3, cy + h / 2 + 3)
                if box[0] < 2 or box[1] < 30 or box[2] > width - 2 or box[3] > height - 20:
                    continue
                clear = float(_box_distance(obstacles, box).min()) if len(obstacles) else 99.0
                for _, _, other in placed:
                    if not (box[2] < other[0] or other[2] < box[0] or box[3] < other[1] or
                            other[3] < box[1]):
                        clear = -99.0
                score = min(clear, 12.0) - radius * 0.05
                if score > best_score:
                    best, best_score = box, score
            if best is not None and best_score >= 5.0 - radius * 0.05:
                break
        if best is None:
            best = (origin[0] + 6, origin[1] + 4, origin[0] + 12 + w, origin[1] + 10 + h)
        placed.append((name, origin, best))
    return placed


def place_labels(img, labels, segments) -> list[tuple]:
    """Draw ``labels`` ((name, origin px)) where :func:`label_boxes` puts them, on a white
    box with a thin leader line to the origin when the label sits away from it."""
    placed = label_boxes(img.shape, labels, segments)
    for name, origin, (x0, y0, x1, y1) in placed:
        near = (int(np.clip(origin[0], x0, x1)), int(np.clip(origin[1], y0, y1)))
        if np.hypot(near[0] - origin[0], near[1] - origin[1]) > 6:
            cv2.line(img, (int(origin[0]), int(origin[1])), near, (120, 120, 120), 1,
                     cv2.LINE_AA)
        cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), (255, 255, 255), -1)
        cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), (190, 190, 190), 1)
        text(img, name, ((x0 + x1) / 2, (y0 + y1) / 2), LABEL_SCALE, INK, 1, align="center",
             valign="middle")
    return placed


def circle(img, centre, radius, colour) -> None:
    cv2.circle(img, centre, radius, colour, -1, cv2.LINE_AA)


def triangle(img, centre, colour, size: int = 8) -> None:
    u, v = centre
    pts = np.array([[u, v - size], [u - size, v + size - 2], [u + size, v + size - 2]], np.int32)
    cv2.fillPoly(img, [pts], colour, cv2.LINE_AA)


def arrow(img, a, b, colour, thickness: int = 2) -> None:
    cv2.arrowedLine(img, a, b, colour, thickness, cv2.LINE_AA, tipLength=0.15)


def cv2_line(img, a, b, colour) -> None:
    cv2.line(img, a, b, colour, 1, cv2.LINE_AA)


def cv2_rect(img, a, b, colour) -> None:
    cv2.rectangle(img, a, b, colour, -1)


def poly(img, pts, colour) -> None:
    cv2.polylines(img, [np.array(pts, np.int32)], True, colour, 2, cv2.LINE_AA)
