"""Overlay images: detected corners (and, later, predicted ones) drawn on the frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from armcal.capture.store.atomic import write_atomic
from armcal.capture.store.session import Session, encode_png
from armcal.solver import Detection


def draw_corners(image: np.ndarray, corners_px: np.ndarray, ids: np.ndarray,
                 colour=(0, 200, 0), label: str | None = None) -> np.ndarray:
    """A BGR copy of ``image`` with (N, 2) corners circled and corner 0 marked by its id."""
    canvas = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    canvas = canvas.copy()
    radius = max(3, int(round(canvas.shape[1] / 320)))
    for (u, v), corner_id in zip(np.asarray(corners_px, float), np.asarray(ids)):
        centre = (int(round(u)), int(round(v)))
        cv2.circle(canvas, centre, radius, colour, 1, cv2.LINE_AA)
        if corner_id == 0:
            cv2.putText(canvas, "0", (centre[0] + radius, centre[1] - radius),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2, cv2.LINE_AA)
    if label:
        cv2.putText(canvas, label, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 255), 2,
                    cv2.LINE_AA)
    return canvas


def write_detection_overlays(session: Session, detections: dict[str, Detection],
                             folder: Path) -> list[Path]:
    """One PNG per frame with its detected corners (or the failure reason) drawn on it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for frame in session.frames:
        det = detections[frame.id]
        label = f"{frame.id}: {len(det.ids)} corners ({det.method})" if det.found else (
            f"{frame.id}: {det.reason}")
        canvas = draw_corners(session.read_image(frame), det.corners_px, det.ids, label=label)
        path = folder / f"{frame.id}_detections.png"
        write_atomic(path, encode_png(canvas))
        paths.append(path)
    return paths
