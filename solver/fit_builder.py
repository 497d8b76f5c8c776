"""Turning a finished least-squares run into a :class:`~armcal.solver.fit.Fit`: parameters,
residuals (in sample, and with the poses as reported), the Jacobian covariance (scaled by the
a-posteriori variance factor) and information matrix, and the state a re-solve starts from."""

from __future__ import annotations

import numpy as np

from armcal.core.errors import DegenerateDataError
from armcal.solver.fit import Convergence, FrameUse, Residuals
from armcal.solver.fit import Fit as SolverFit
from armcal.solver.handeye import HandEye
from armcal.solver.lsq import free_indices
from armcal.solver.observability import information_report
from armcal.solver.rejection import frame_stats
from armcal.solver.residuals import (
    corrections_of,
    evaluate,
    intrinsics_of,
    make_layout,
    transforms_of,
)


def _reported_pose_rms(problem, frames, theta, L) -> float:
    """RMS corner distance (px) over every corner of ``frames`` with the robot poses as
    reported (no corrections, nothing rejected), at the solution ``theta``."""
    plain = make_layout(problem, frames).with_(intrinsics=intrinsics_of(L, theta),
                                               refine_intrinsics=False)
    r = evaluate(plain, theta[plain.index.globals])[:2 * plain.n_points].reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1))))


def build_fit(problem, opt, guess, L, f, rows, run) -> SolverFit:
    """The solution of run ``f`` on layout ``L`` (``rows``: the trimmed cost's kept corner
    rows; ``run``: the solve's frames, masks, rejections, sigmas and priors). Raises
    DegenerateDataError when the information matrix is numerically singular."""
    r = evaluate(L, f.theta)
    P, ix = L.n_points, L.index
    _, rms_px, _ = frame_stats(L, r)
    X, Y = transforms_of(f.theta)
    s = float(f.theta[ix.scale] * L.s0)
    intr = intrinsics_of(L, f.theta)
    delta = corrections_of(L, f.theta)
    gidx = free_indices(L, opt.fix_square_size, not opt.refine_k3)
    names = ix.names(problem.setup)
    params = np.concatenate([f.theta[ix.transforms], [s]])
    if L.refine_intrinsics:
        params = np.concatenate([params, [intr.K[0, 0], intr.K[1, 1], intr.K[0, 2],
                                          intr.K[1, 2]], intr.dist])
    scale = np.ones(len(names))          # theta units -> parameters' units (m, px)
    scale[ix.scale] = L.s0
    if L.refine_intrinsics:
        K0 = L.intrinsics.K
        fx = ix.intrinsics.start                                  # fx fy cx cy
        scale[fx:fx + 4] = [K0[0, 0], K0[1, 1], K0[0, 0], K0[1, 1]]
    rc = r[:2 * P] if rows is None else r[rows]
    r_prior = r[2 * P + 6 * ix.n_frames:]
    dof = rc.size + r_prior.size - gidx.size
    corner_post = float(np.sqrt(np.sum(rc**2) / max(rc.size - gidx.size, 1)) * run.sigma_px)
    J = f.jacobian
    info = J.T @ J
    cov, note = None, ""
    free_names = tuple(names[i] for i in gidx)
    try:
        information_report(info, free_names)  # refuses a singular one, naming its null space
        wr = np.concatenate([f.weights[:rc.size] * rc**2, r[2 * P:] ** 2])
        var_factor = float(np.sum(wr) / max(dof, 1))
        C = np.zeros((len(names), len(names)))
        C[np.ix_(gidx, gidx)] = np.linalg.inv(info) * var_factor
        cov = C * np.outer(scale, scale)
        note = (f"sampling error from corner noise ({run.sigma_px:.3g} px)"
                + (" and robot pose error" if L.corrections else "")
                + f" at the solution; scaled by the a-posteriori variance factor "
                  f"{var_factor:.3g}"
                + ("; square size fixed (zero variance)" if opt.fix_square_size else "")
                + ("; trimmed residuals understate the noise" if opt.cost == "trimmed" else ""))
    except np.linalg.LinAlgError as exc:
        note = f"no covariance: information matrix not invertible ({exc})"
    except DegenerateDataError:
        raise
    fids = L.frame_ids
    frames = list(run.frames) if opt.cost == "robust" else list(guess.usable_frames)
    masks = run.masks
    n_total = int(sum(problem.observations[i].corner_ids.size for i in frames))
    n_used = int(rows.size // 2) if rows is not None else int(P)
    sigma = run.robot_sigma
    corner_px = np.sqrt(np.sum(rc.reshape(-1, 2) ** 2, axis=1)) * run.sigma_px  # (n,) px
    residuals = Residuals(
        rms_px=float(np.sqrt(np.mean(corner_px ** 2))),
        p95_px=float(np.percentile(corner_px, 95)),
        n_corners_used=n_used, n_corners_total=n_total,
        rms_reported_poses_px=_reported_pose_rms(problem, frames, f.theta, L),
        corner_sigma_px=corner_post,
        per_frame_rms_px={fid: float(v) for fid, v in zip(fids, rms_px, strict=True)},
        poses_corrected=bool(L.corrections))
    convergence = Convergence(bool(f.converged), f.message, opt.cost, guess.method,
                              float(f.initial_cost), float(f.final_cost), int(run.iters),
                              int(run.nfev))
    return SolverFit(
        hand_eye=HandEye(problem.setup, X, Y, s, intr), convergence=convergence,
        residuals=residuals,
        frames=FrameUse(fids, tuple(run.rej_frames), (), tuple(run.rej_points)),
        parameters=params, parameter_names=names, covariance=cov, covariance_note=note,
        options=opt, frame_indices=tuple(frames),
        point_masks=tuple(masks[i].copy() for i in frames),
        corrections_theta=np.asarray(delta), corner_sigma_weight_px=float(run.sigma_px),
        square_size_fixed=opt.fix_square_size, intrinsics_refined=L.refine_intrinsics,
        robot_sigma=sigma if L.corrections else None,
        robot_sigma_preset=opt.robot_sigma if L.corrections else None,
        robot_sigma_estimated=bool(opt.estimate_robot_sigma and L.corrections),
        robot_sigma_limited=bool(run.sigma_limited), priors=run.priors,
        intrinsics_given=problem.intrinsics,
        tcp_centre_m=np.mean([problem.observations[i].T_base_tcp[:3, 3] for i in frames],
                             axis=0),
        information=info, free_names=free_names, initial_guess=guess)
