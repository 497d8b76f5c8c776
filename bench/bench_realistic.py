"""armcal on realistic simulated cells: the arm's kinematic errors, factory intrinsics a little
off, a board a little off its nominal size. Do the error bars cover the truth?

Run: ``python bench/bench_realistic.py [--cells 24] [--resamples 100] [--seed 300] [--exact]``.

Each cell (:func:`armcal.solver.synthetic.make_scene`): both setups alternately, 8-30 frames, a
UR10e whose DH parameters are perturbed so that its reported tool pose is 0.5-3 mm RMS from the
true one (smooth in the pose, like a real arm), the intrinsics handed to the solver 0-1.5 % off
in focal length (and 400 x that in px of principal point), the nominal square size 0-3 % off,
board tilts up to 35 deg (every third cell narrow: 8-15 deg), corner noise 0.15 px,
repeatability 0.05 mm / 0.01 deg.

``--exact``: exact-model cells instead: exact kinematics (the arm repeats to 0.05 mm / 0.01
deg), the given intrinsics exact, the nominal square exact, 20 frames; the error is compared with
the Cramer-Rao bound of the robust model (the CRB columns: RMS error over RMS bound).

Estimators, each on the same frames:

- armcal: the default solve as ``armcal solve`` runs it (robust cost, the arm's error level
  estimated from the data, the square size and the given intrinsics held at their priors unless
  the frames determine them and predict better (armcal.solver.prior_choice), the robot pose
  model chosen by 5-fold cross-validation), with its bootstrap error bars
  (``--resamples``, common-mode floor included); beside it the free fit (every prior group free,
  the per-frame pose corrections kept: the last release's answer before its pose-model choice);
- plain BA: least squares over every corner with the robot poses exact, the intrinsics as given,
  the square size free (what most tools do);
- OpenCV PARK: the closed-form ``calibrateHandEye`` with PnP board poses (nominal square).

Columns: the camera position error against the truth (mm), armcal's 1-sigma (the norm of the
per-axis std, so that error / 1-sigma is about 1 on average for a calibrated Gaussian and
exceeds 2 with probability under 1 %), and the ratio. Targets (issue 10): ratio < 3 in every
cell and < 2 in 90 % of them; armcal's median error at most half the better of the other two.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from armcal.core.transforms import rotation_angle_between
from armcal.solver.analysis import analyse, verdict_of
from armcal.solver.cramer_rao import cramer_rao_bound
from armcal.solver.initial_guess import initial_guess
from armcal.solver.model_choice import choose_pose_model
from armcal.solver.prior_choice import hold_or_refine
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap

ARMCAL = SolveOptions(refine_intrinsics=True, intrinsics_prior=FACTORY_INTRINSICS_PRIOR)
PLAIN = SolveOptions(cost="plain")


def cells(n: int, seed0: int, exact: bool = False):
    """``n`` (seed, SceneConfig) of realistic cells (or exact-model ones)."""
    rng = np.random.default_rng(seed0)
    for k in range(n):
        setup = ("eye-to-hand", "eye-in-hand")[k % 2]
        if exact:
            yield seed0 + k, SceneConfig(setup=setup, n_poses=20)
            continue
        yield seed0 + k, SceneConfig(setup=setup, n_poses=int(rng.integers(8, 31)),
                                     nominal_factor=1 + rng.uniform(-0.03, 0.03),
                                     kinematic_error_mm=rng.uniform(0.5, 3.0),
                                     focal_error=rng.uniform(-0.015, 0.015),
                                     max_tilt_deg=float(rng.uniform(8, 15)) if k % 3 == 2
                                     else 35.0)


def camera_error(T: np.ndarray, truth) -> tuple[float, float]:
    """(position mm, rotation deg) of a camera-side transform against the truth."""
    X = truth.hand_eye.T_mount_camera
    return (float(np.linalg.norm(T[:3, 3] - X[:3, 3]) * 1e3),
            float(np.degrees(rotation_angle_between(T, X))))


def run_cell(seed: int, cfg: SceneConfig, resamples: int) -> dict:
    problem, truth = make_scene(seed, cfg)
    guess = initial_guess(problem)
    t0 = time.perf_counter()
    robust = solve(problem, ARMCAL, guess=guess)
    held = hold_or_refine(problem, robust, folds=5, seed=seed)
    choice = choose_pose_model(problem, held.fit, folds=5, seed=seed)
    res = choice.fit
    boot = bootstrap(choice.problem, res, n_resamples=resamples, seed=seed, workers=2)
    seconds = time.perf_counter() - t0
    axis = boot.transforms[res.setup.camera_transform]
    e_t, e_r = camera_error(res.hand_eye.T_mount_camera, truth)
    sd_t = float(np.linalg.norm(axis.translation_std_mm))
    sd_r = float(np.linalg.norm(axis.rotation_std_deg))
    plain = solve(problem, PLAIN, guess=guess)
    priors_held = solve(problem, dataclasses.replace(ARMCAL, fix_square_size=True,
                                                     refine_intrinsics=False), guess=guess)
    d = (res.hand_eye.T_mount_camera - priors_held.hand_eye.T_mount_camera)[:3, 3] * 1e3
    held_sigma = float(np.max(np.abs(d) / np.asarray(axis.translation_std_mm)))
    return {"held_sigma": held_sigma, "seed": seed, "setup": cfg.setup, "frames": cfg.n_poses,
            "tilt": cfg.max_tilt_deg,
            "kin_mm": truth.kinematic_rms_mm, "focal_pct": cfg.focal_error * 100,
            "square_pct": (cfg.nominal_factor - 1) * 100, "err_mm": e_t, "err_deg": e_r,
            "sd_mm": sd_t, "sd_deg": sd_r, "ratio": e_t / sd_t, "ratio_rot": e_r / sd_r,
            "plain_mm": camera_error(plain.hand_eye.T_mount_camera, truth)[0],
            "park_mm": camera_error(guess.candidates["PARK"].T_mount_camera, truth)[0],
            "robot_mm": robust.robot_sigma.translation_m * 1e3, "seconds": seconds,
            "model": "reported" if choice.chosen == "poses as reported" else "corrections",
            "corr_mm": camera_error(robust.hand_eye.T_mount_camera, truth)[0],
            "warnings": len(analyse(choice.problem, res).findings + choice.findings),
            "held": "/".join(d.quantity.split()[0] for d in held.decisions
                             if d.decision == "held") or "-",
            "attention": any(d.pulled for d in held.decisions),
            "says_so": bool(verdict_of(held.decisions, held.priors_held_shift).reasons
                            or verdict_of(held.decisions, held.priors_held_shift).notes),
            "crb_mm": float(np.linalg.norm(cramer_rao_bound(problem, truth).camera
                                           .position_std_mm))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=24)
    ap.add_argument("--resamples", type=int, default=100)
    ap.add_argument("--seed", type=int, default=300)
    ap.add_argument("--exact", action="store_true", help="exact-model cells (against the CRB)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = [run_cell(seed, cfg, args.resamples)
            for seed, cfg in cells(args.cells, args.seed, args.exact)]
    print("| cell | setup | frames | tilt deg | arm error mm | focal off | square off | held | "
          "pose model | armcal mm | 1-sigma mm | error / 1-sigma | rot error / 1-sigma | "
          "CRB mm | free fit mm | plain BA mm | PARK mm | arm level est. mm/axis | "
          "from priors held (sigma) |")
    print("| --- " * 19 + "|")
    for r in rows:
        print(f"| {r['seed']} | {r['setup']} | {r['frames']} | {r['tilt']:.0f} | "
              f"{r['kin_mm']:.2f} | {r['focal_pct']:+.2f} % | {r['square_pct']:+.2f} % | "
              f"{r['held']}{' (!)' if r['attention'] else ''} | {r['model']} | "
              f"{r['err_mm']:.2f} | {r['sd_mm']:.2f} | {r['ratio']:.2f} | "
              f"{r['ratio_rot']:.2f} | {r['crb_mm']:.2f} | {r['corr_mm']:.2f} | "
              f"{r['plain_mm']:.2f} | {r['park_mm']:.1f} | {r['robot_mm']:.2f} | "
              f"{r['held_sigma']:.1f}{'' if r['says_so'] or r['held_sigma'] <= 3 else ' (unsaid)'}"
              " |")
    e = np.array([r["err_mm"] for r in rows])
    ratio = np.array([r["ratio"] for r in rows])
    ratio_rot = np.array([r["ratio_rot"] for r in rows])
    plain = np.array([r["plain_mm"] for r in rows])
    park = np.array([r["park_mm"] for r in rows])
    print()
    print("| estimator | median mm | 90th percentile mm | max mm |")
    print("| --- | --- | --- | --- |")
    corr = np.array([r["corr_mm"] for r in rows])
    free = "armcal free fit (every prior free, pose corrections: the last release's answer)"
    for name, v in (("armcal (default: pose model chosen)", e), (free, corr),
                    ("plain BA", plain), ("OpenCV PARK", park)):
        print(f"| {name} | {np.median(v):.2f} | {np.percentile(v, 90):.2f} | {v.max():.2f} |")
    best = min(np.median(plain), np.median(park))
    print()
    print(f"error / 1-sigma (position): max {ratio.max():.2f}, {np.mean(ratio < 2):.0%} of cells "
          f"under 2, {np.mean(ratio < 3):.0%} under 3, median {np.median(ratio):.2f}; "
          f"(rotation): max {ratio_rot.max():.2f}, {np.mean(ratio_rot < 2):.0%} under 2")
    print(f"armcal median {np.median(e):.2f} mm = {np.median(e) / best:.2f} x the better "
          f"baseline median ({best:.2f} mm); solve + model choice + {args.resamples}-resample "
          "bootstrap "
          f"{np.median([r['seconds'] for r in rows]):.1f} s median per cell; pose model "
          f"'poses as reported' chosen in {sum(r['model'] == 'reported' for r in rows)} of "
          f"{len(rows)} cells; "
          f"whole bench {time.perf_counter() - t0:.0f} s")
    crb = np.array([r["crb_mm"] for r in rows])
    far = [r for r in rows if r["held_sigma"] > 3]
    print(f"default vs the priors-held answer (square fixed, intrinsics held): at most "
          f"{max(r['held_sigma'] for r in rows):.2f} sigma on an axis; beyond 3 sigma in "
          f"{len(far)} cells, of which {sum(r['says_so'] for r in far)} say so in the verdict "
          f"({sum(r['attention'] for r in far)} 'needs attention')")
    print(f"RMS error / RMS Cramer-Rao bound: {np.sqrt(np.mean(e ** 2) / np.mean(crb ** 2)):.2f}"
          f" (per cell: median {np.median(e / crb):.2f}, max {np.max(e / crb):.2f}); verdict "
          f"'needs attention' in {sum(r['attention'] for r in rows)} of {len(rows)} cells")


if __name__ == "__main__":
    main()
