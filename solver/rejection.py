"""Outlier rejection for the robust cost, built so that it cannot eat a model mismatch.

A frame is rejected when its normalised residual (corner rows and its pose prior, in sigmas) is
far beyond the other frames'. A corner is rejected when its residual is beyond
``point_outlier_threshold`` sigmas, but never more than ``max_rejected_corners_per_frame`` of one
frame's corners and ``max_rejected_corner_fraction`` of all corners: a frame with many large
residuals disagrees as a whole (a pose error, a smooth residual field), and peeling its corners
off one by one would hide that. Each rejected frame is classified by its own consistency: if the
frame alone fits its board well (its PnP residual is small) but not the solution, it is a *pose
disagreement* (the reported pose is wrong, or the image is paired with the wrong pose); if it
does not fit even alone, its corners are bad (a misdetection, blur).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.core.frames import tool_pose
from armcal.core.transforms import invert_T, rotvec_of
from armcal.solver.fit import CornerNote, FrameNote
from armcal.solver.residuals import Layout, transforms_of
from armcal.solver.state_index import StateIndex


def frame_stats(L: Layout, r: np.ndarray):
    """Per used frame: normalised RMS (sigma units, corner rows + pose prior rows), RMS px;
    and every corner's residual distance in sigmas."""
    P, F = L.n_points, L.n_frames
    rc = r[:2 * P].reshape(-1, 2)
    n = np.bincount(L.frame_index, minlength=F)
    ssq = np.bincount(L.frame_index, (rc**2).sum(axis=1), minlength=F)
    prior = (r[2 * P:2 * P + 6 * F].reshape(F, 6) ** 2).sum(axis=1) if L.corrections \
        else np.zeros(F)
    z = np.sqrt((ssq + prior) / (2 * n + (6 if L.corrections else 0)))
    return z, np.sqrt(ssq / n) * L.sigma_px, np.linalg.norm(rc, axis=1)


@dataclass(frozen=True)
class Rejections:
    """One round's new rejections: frames (observation index, z, median z, RMS px) and
    corners (observation index, corner id, CornerNote)."""

    frames: list
    points: list

    def __bool__(self) -> bool:
        return bool(self.frames or self.points)


def pose_scores(L: Layout, theta: np.ndarray, cov_diag: np.ndarray | None) -> np.ndarray:
    """(F,) each frame's pose correction in prior sigmas, normalised by its redundancy:
    ``sqrt(sum(delta'^2) / sum(1 - C_kk))`` (about 1 for a frame that fits the arm's level;
    zeros without corrections)."""
    if not L.corrections or cov_diag is None:
        return np.zeros(L.n_frames)
    d = theta[L.index.corrections].reshape(-1, 6)
    red = np.clip(1.0 - cov_diag, 1e-6, 1.0)
    return np.sqrt((d ** 2).sum(axis=1) / red.sum(axis=1))


def find_outliers(L: Layout, r: np.ndarray, frames: list[int], opt, n_start: int,
                  n_corners_total: int, n_rejected_corners: int,
                  pose_z: np.ndarray | None = None) -> Rejections:
    """New frame and corner rejections after a robust round (see the module docstring).

    A frame is an outlier when its normalised residual ``z`` is far beyond the others', or
    when its pose correction (``pose_z``, :func:`pose_scores`) is: a pose 20 mm off among poses
    good to a millimetre shows in its correction, while its corners, which the correction fits,
    may not stand out."""
    z, rms_px, dist_sigma = frame_stats(L, r)
    med = float(np.median(z))
    limit = max(opt.frame_outlier_threshold, 3.0 * med)
    pz = np.zeros(L.n_frames) if pose_z is None else np.asarray(pose_z, float)
    pose_limit = max(4.0, 3.0 * float(np.median(pz)))
    score = np.maximum(z / limit, pz / pose_limit)
    budget = min(int(np.floor(opt.max_rejected_fraction * n_start)) - (n_start - len(frames)),
                 len(frames) - 3)
    bad = [k for k in np.argsort(-score) if score[k] > 1.0][:max(budget, 0)]
    new_frames = [(frames[k], float(z[k]), med, float(rms_px[k])) for k in bad]
    bad_set = set(bad)
    per_frame = np.bincount(L.frame_index, minlength=L.n_frames)
    cap_frame = np.floor(opt.max_rejected_corners_per_frame * per_frame).astype(int)
    total_budget = int(opt.max_rejected_corner_fraction * n_corners_total) - n_rejected_corners
    far = np.flatnonzero(dist_sigma > opt.point_outlier_threshold)
    far = far[np.argsort(-dist_sigma[far])]
    taken = np.zeros(L.n_frames, int)
    over = np.bincount(L.frame_index[far], minlength=L.n_frames)
    new_points = []
    for p in far:
        k = int(L.frame_index[p])
        # a frame with more far corners than its cap disagrees as a whole: keep its corners
        # (the frame test above, or the pose prior, deals with it)
        if k in bad_set or over[k] > cap_frame[k] or taken[k] >= cap_frame[k]:
            continue
        if len(new_points) >= total_budget:
            break
        taken[k] += 1
        new_points.append((frames[k], int(L.corner_ids[p]), CornerNote(
            L.frame_ids[k], int(L.corner_ids[p]), f"residual {dist_sigma[p] * L.sigma_px:.2f} px"
            f" ({dist_sigma[p]:.1f} sigma > {opt.point_outlier_threshold:g})")))
    return Rejections(new_frames, new_points)


def pose_disagreement(problem, theta, guess, i: int) -> tuple[float, float]:
    """How far (mm, deg) the reported tool pose of observation ``i`` is from the pose its own
    board view (PnP) implies under the solution ``theta``."""
    X, Y = transforms_of(theta)
    o = problem.observations[i]
    T_cb = guess.T_camera_board[o.frame_id].copy()
    T_cb[:3, 3] *= theta[StateIndex.scale]   # PnP used the nominal square size
    E = invert_T(o.T_base_tcp) @ tool_pose(problem.setup, X, T_cb, Y)
    return float(np.linalg.norm(E[:3, 3]) * 1e3), float(np.rad2deg(np.linalg.norm(rotvec_of(E))))


def frame_reasons(problem, theta, guess, stats, sigma_px: float) -> list[FrameNote]:
    """Rejected frames with their reason and kind, measured at the final solution (the round
    that flagged a frame may still have been pulled by the other outliers)."""
    out = []
    for i, z, med, rms in stats:
        o = problem.observations[i]
        dt, dr = pose_disagreement(problem, theta, guess, i)
        alone = guess.pnp_rms_px.get(o.frame_id, float("inf"))
        if alone <= 3.0 * sigma_px * np.sqrt(2) or alone < 0.5 * rms:
            kind = (f"pose disagreement: the frame alone fits its board to {alone:.2f} px, but "
                    f"its reported tool pose is {dt:.1f} mm / {dr:.2f} deg from the pose the "
                    "image implies (a wrong pose, or the image paired with another pose?)")
        else:
            kind = (f"bad corners: the frame does not fit even alone ({alone:.2f} px RMS; "
                    "misdetection or blur?); its pose differs by "
                    f"{dt:.1f} mm / {dr:.2f} deg")
        out.append(FrameNote(o.frame_id, f"residual {z:.1f} sigma vs median {med:.2f} "
                                             f"(RMS {rms:.2f} px): {kind}"))
    return out
