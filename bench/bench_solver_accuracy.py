"""Solver accuracy over a suite of synthetic scenes, against the Cramer-Rao bound (CRB).

Run: ``python bench/bench_solver_accuracy.py [--scenes 30] [--resamples 100] [--seed 0]``.

Suite: random cells (both setups), 8-40 poses, robot pose noise 0.05 mm / 0.01 deg per axis,
corner noise 0.1-0.2 px, nominal square 2.5 % off. Conditions:

- clean: intrinsics known;
- outliers: every 4th scene gets 2-3 frames whose reported pose is 20 mm off (CRB over the
  good frames: no estimator can use a frame whose pose error is unknown);
- estimated intrinsics: every 3rd scene again, intrinsics from ``cv2.calibrateCamera`` on the
  same corners (CRB with the intrinsics free);
- the 3-of-25-frames-20-mm-off case on 10 further scenes;
- robot noise other than the default prior (12 scenes each way), default vs estimated sigmas.

Estimators: armcal (robust default), armcal ``trimmed`` (the method's cost, docs/method.md), a plain
13-parameter least squares that takes robot poses as exact, and OpenCV's seven closed-form
methods. Errors are the camera's position (mm) and rotation (deg) against the truth. Ratios are
RMS error over RMS CRB (``sqrt(mean err^2) / sqrt(mean trace(CRB))``, dominated by the
scenes with the largest bound) and, in the last columns, the per-scene normalised version
``sqrt(mean(err^2 / trace(CRB)))`` that weighs every scene alike.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from armcal.core.transforms import rotation_angle_between
from armcal.solver.camera_model import Intrinsics
from armcal.solver.cramer_rao import cramer_rao_bound
from armcal.solver.initial_guess import METHODS, initial_guess
from armcal.solver.problem import CalibrationProblem, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap, jacobian_uncertainty


def err(X, truth):
    return (np.linalg.norm(X[:3, 3] - truth.hand_eye.T_mount_camera[:3, 3]) * 1e3,
            np.rad2deg(rotation_angle_between(X, truth.hand_eye.T_mount_camera)))


def estimated_intrinsics(problem: CalibrationProblem) -> Intrinsics:
    """Zhang's method (cv2.calibrateCamera) on the problem's own corners, nominal board."""
    obj = problem.board.corner_points().astype(np.float32)
    objs = [obj[o.corner_ids] for o in problem.observations]
    imgs = [o.corners_px.astype(np.float32) for o in problem.observations]
    size = (problem.intrinsics.width, problem.intrinsics.height)
    rms, K, dist, _, _ = cv2.calibrateCamera(objs, imgs, size, None, None)
    return Intrinsics(size[0], size[1], K, dist.ravel()[:5], rms_px=float(rms))


def run_scene(problem, truth, frames_crb, free_intrinsics=False, extra=()):
    """Errors of every estimator and the CRB of one scene."""
    crb = cramer_rao_bound(problem, truth, frames=frames_crb, free_intrinsics=free_intrinsics)
    out = {"crb": (crb.camera.position_rms_mm, crb.camera.rotation_rms_deg)}
    guess = initial_guess(problem)
    t = time.perf_counter()
    res = solve(problem, guess=guess)
    out["time"] = time.perf_counter() - t
    out["armcal"] = err(res.hand_eye.T_mount_camera, truth)
    out["rejected"] = {r.frame for r in res.frames.rejected}
    out["result"] = res
    for name, cost in (("trimmed", "trimmed"), ("plain LSQ", "plain")):
        fit = solve(problem, SolveOptions(cost=cost), guess=guess)
        out[name] = err(fit.hand_eye.T_mount_camera, truth)
    for name, opt in extra:
        out[name] = err(solve(problem, opt, guess=guess).hand_eye.T_mount_camera, truth)
    for m in METHODS:
        c = guess.candidates[m]
        out[m] = err(c.T_mount_camera, truth) if c.T_mount_camera is not None else (np.nan, np.nan)
    return out


def table(title, rows, names):
    crb = np.array([r["crb"] for r in rows])
    crb_t, crb_r = np.sqrt(np.mean(crb[:, 0] ** 2)), np.sqrt(np.mean(crb[:, 1] ** 2))
    arm = np.array([r["armcal"] for r in rows])
    arm_t, arm_r = np.sqrt(np.mean(arm[:, 0] ** 2)), np.sqrt(np.mean(arm[:, 1] ** 2))
    print(f"\n## {title}: {len(rows)} scenes; RMS CRB {crb_t:.3f} mm, {crb_r:.4f} deg")
    print(f"{'estimator':<14} {'pos mm':>9} {'pos/CRB':>8} {'rot deg':>9} {'rot/CRB':>8} "
          f"{'pos/armcal':>10} {'rot/armcal':>10} {'per-scene pos/CRB, rot/CRB':>27}")
    for n in names:
        e = np.array([r[n] for r in rows])
        t, q = np.sqrt(np.nanmean(e[:, 0] ** 2)), np.sqrt(np.nanmean(e[:, 1] ** 2))
        zt = np.sqrt(np.nanmean((e[:, 0] / crb[:, 0]) ** 2))
        zr = np.sqrt(np.nanmean((e[:, 1] / crb[:, 1]) ** 2))
        print(f"{n:<14} {t:9.3f} {t / crb_t:8.2f} {q:9.4f} {q / crb_r:8.2f} "
              f"{t / arm_t:10.1f} {q / arm_r:10.1f} {zt:18.2f} {zr:8.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=30)
    ap.add_argument("--resamples", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    names = ["armcal", "trimmed", "plain LSQ", *METHODS]
    clean, outl, est, boot = [], [], [], []
    t0 = time.perf_counter()
    for i in range(args.scenes):
        setup = "eye-to-hand" if i % 2 == 0 else "eye-in-hand"
        n_poses = int(rng.integers(8, 41))
        cfg = dict(setup=setup, n_poses=n_poses, corner_sigma_px=float(rng.uniform(0.1, 0.2)),
                   nominal_factor=1.025, robot_sigma_translation_m=5e-5,
                   robot_sigma_rotation_rad=float(np.deg2rad(0.01)))
        seed = 10_000 * (args.seed + 1) + i
        problem, truth = make_scene(seed, SceneConfig(**cfg))
        r = run_scene(problem, truth, None)
        clean.append(r)
        u = bootstrap(problem, r["result"], args.resamples, seed=i, workers=2)
        j = jacobian_uncertainty(r["result"])
        name = next(iter(u.transforms))
        X, X_true = r["result"].hand_eye.T_mount_camera, truth.hand_eye.T_mount_camera
        e_t = (X[:3, 3] - X_true[:3, 3]) * 1e3
        d = X[:3, :3] @ X_true[:3, :3].T
        e_r = np.rad2deg(np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / 2)
        boot.append((e_t, e_r, u.transforms[name], j.transforms[name]))
        if i % 4 == 3:
            k = 2 + (i // 4) % 2
            po, tro = make_scene(seed, SceneConfig(**cfg, n_outlier_frames=min(k, n_poses // 4)))
            good = [m for m, f in enumerate(po.frame_ids) if f not in tro.outlier_frame_ids]
            ro = run_scene(po, tro, good)
            ro["named"] = ro["rejected"] == set(tro.outlier_frame_ids)
            outl.append(ro)
        if i % 3 == 2:
            pe = CalibrationProblem(problem.setup, problem.board, estimated_intrinsics(problem),
                                    problem.observations)
            est.append(run_scene(pe, truth, None, free_intrinsics=True,
                                 extra=[("armcal+intr", SolveOptions(refine_intrinsics=True))]))
        print(f"scene {i:2d} {setup:<11} {n_poses:2d} poses: armcal {r['armcal'][0]:.3f} mm "
              f"(CRB {r['crb'][0]:.3f}), solve {r['time'] * 1e3:.0f} ms", flush=True)
    table("clean scenes, intrinsics known", clean, names)
    table("scenes with 2-3 outlier frames (CRB over good frames)", outl, names)
    print("   outlier frames named exactly:", sum(r["named"] for r in outl), "of", len(outl))
    table("intrinsics estimated by cv2.calibrateCamera (CRB with intrinsics free)", est,
          names[:3] + ["armcal+intr"] + names[3:])

    case = []
    for i in range(10):
        setup = "eye-to-hand" if i % 2 == 0 else "eye-in-hand"
        problem, truth = make_scene(90_000 + i, SceneConfig(setup=setup, n_poses=25,
                                                            n_outlier_frames=3,
                                                            nominal_factor=1.025))
        good = [m for m, f in enumerate(problem.frame_ids) if f not in truth.outlier_frame_ids]
        r = run_scene(problem, truth, good)
        full = cramer_rao_bound(problem, truth)
        r["crb_all"] = (full.camera.position_rms_mm, full.camera.rotation_rms_deg)
        r["named"] = r["rejected"] == set(truth.outlier_frame_ids)
        case.append(r)
    table("3 of 25 frames with a 20 mm pose error (CRB over the 22 good frames)", case, names)
    crb_all = np.array([r["crb_all"] for r in case])
    arm = np.array([r["armcal"] for r in case])
    print(f"   vs CRB of all 25 frames as if clean: pos "
          f"{np.sqrt(np.mean(arm[:, 0] ** 2) / np.mean(crb_all[:, 0] ** 2)):.2f}, rot "
          f"{np.sqrt(np.mean(arm[:, 1] ** 2) / np.mean(crb_all[:, 1] ** 2)):.2f}; "
          f"outlier frames named exactly in {sum(r['named'] for r in case)} of {len(case)}")

    # The default robot sigmas (0.05 mm, 0.01 deg) equal the suite's noise. How much does a
    # wrong prior cost, and does estimating it (estimate_robot_sigma) recover the loss?
    for label, st, sr in (("robot noise 3x / 2x the default prior (0.15 mm, 0.02 deg)", 1.5e-4,
                           0.02), ("robot noise 0.4x / 0.5x the default (0.02 mm, 0.005 deg)",
                                   2e-5, 0.005)):
        mis = []
        for i in range(12):
            setup = "eye-to-hand" if i % 2 == 0 else "eye-in-hand"
            problem, truth = make_scene(70_000 + i, SceneConfig(
                setup=setup, n_poses=int(rng.integers(8, 41)), nominal_factor=1.025,
                robot_sigma_translation_m=st, robot_sigma_rotation_rad=float(np.deg2rad(sr)),
                corner_sigma_px=float(rng.uniform(0.1, 0.2))))
            mis.append(run_scene(problem, truth, None, extra=[
                ("armcal+est.sig", SolveOptions(estimate_robot_sigma=True))]))
        table(label, mis, ["armcal", "armcal+est.sig", "plain LSQ"])

    e_t = np.array([b[0] for b in boot])
    e_r = np.array([b[1] for b in boot])
    print(f"\n## predicted std / actual error spread over the {len(boot)} clean scenes "
          "(RMS over scenes and axes)")
    for label, k in (("bootstrap", 2), ("jacobian", 3)):
        s_t = np.array([b[k].translation_std_mm for b in boot])
        s_r = np.array([b[k].rotation_std_deg for b in boot])
        print(f"{label:<10} position {np.sqrt(np.mean(s_t**2) / np.mean(e_t**2)):.2f}   "
              f"rotation {np.sqrt(np.mean(s_r**2) / np.mean(e_r**2)):.2f}")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
