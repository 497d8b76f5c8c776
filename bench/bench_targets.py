"""Tag targets (issue 15) against the truth: corner accuracy per refinement, detection under
partial view and uneven light, time per frame, and hand-eye accuracy on simulated cells beside
a checkerboard at the same poses.

Run: ``python bench/bench_targets.py [--section corners|detection|cells|all] [--views 12]
[--cells 3] [--frames 25] [--resamples 30] [--seed 500] [--arm-error-mm 1.0]``.

Every image is rendered (drivers/sim/render.py: exact distortion, 4x4 supersampling, blur,
noise, uneven light), so the true corner pixels are known.

1. corners: each target in ``--views`` random full views through the simulated cell's camera
   (1280x720, f 1850 px, its distortion; blur 0.7 px, noise 2 grey levels, light 15 % uneven),
   0.6-1.3 m away, tilted up to 45 deg; every refinement the detector offers. Columns: corners
   found of those visible, RMS error per axis against the truth (px), 95th percentile and
   largest radial error, mean time per frame (detection + refinement).
2. detection: the default detector (``detect_board``) on views in five conditions: full view;
   partial (the target's centre 0-8 % of the width inside the image's left or right edge, so
   that about half of it is out); uneven light (gain 0.25 at the left edge to 1.75 at the right,
   exposure 0.8); dark (exposure 0.3); blurred (sigma 2 px). Columns: views found, corners found
   of those visible (in found views), their RMS error (px), time per frame (ms).
3. cells: :func:`armcal.solver.synthetic.make_scene` cells (both setups; a UR10e with 1 mm RMS
   kinematic error (``--arm-error-mm``), factory intrinsics 1 % off, the nominal size 2 % off),
   the same robot poses and camera for every target; each target is fixed where the
   checkerboard was (same plane, same centre), rendered through the true camera and detected;
   armcal's default solve with its bootstrap error bars (``--resamples``). Columns: frames
   used, camera position error against the truth (mm), armcal's 1-sigma (norm of the per-axis
   std), error / 1-sigma, the same for rotation, the corner noise the solver estimated (px).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.core.frames import T_camera_board
from armcal.core.transforms import make_T, rotation_angle_between
from armcal.drivers.sim.render import render_board
from armcal.solver.analysis import analyse
from armcal.solver.board import board_from_dict
from armcal.solver.camera_model import Intrinsics
from armcal.solver.detection.apriltag import TAG_REFINERS, find_tags
from armcal.solver.detection.cascade import detect_board
from armcal.solver.detection.image import to_grey
from armcal.solver.detection.types import DetectorSettings
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import CalibrationProblem, Observation, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap

#: The simulated cell's true camera (configs/sim_cell.yaml).
SIM_CAMERA = Intrinsics(1280, 720, np.array([[1850.0, 0.0, 641.3], [0.0, 1850.8, 358.2],
                                             [0.0, 0.0, 1.0]]),
                        np.array([-0.092, 0.114, 0.00042, -0.00031, -0.041]))
SIM_LOOK = {"blur_sigma_px": 0.7, "noise_std": 2.0, "light_gradient": 0.15}

CHECKER = board_from_dict({"type": "checkerboard", "inner_corners": [9, 6],
                           "square_size": 0.025})
TARGETS = {
    "checkerboard 9x6, 25 mm": CHECKER,
    "ChArUco 5x7, 36 mm": board_from_dict({"type": "charuco", "squares": [5, 7],
                                           "square_size": 0.036, "marker_size": 0.018,
                                           "dictionary": "DICT_6X6_250"}),
    "AprilTag 36h11, 48 mm": board_from_dict({"type": "apriltag", "family": "tag36h11",
                                              "tag_size": 0.048, "ids": [10]}),
    "4 AprilTags 25h9, 2 planes": board_from_dict({
        "type": "apriltag", "family": "tag25h9", "tag_size": 0.04, "ids": [0, 1, 2, 3],
        "tag_poses": [[-0.1, -0.04, 0, 0, 0, 0], [-0.1, 0.04, 0, 0, 0, 0],
                      [0.1, -0.04, -0.02, 0, -0.35, 0], [0.1, 0.04, -0.02, 0, -0.35, 0]]}),
    "AprilGrid 4x3, 45 mm (Kalibr)": board_from_dict({
        "target_type": "aprilgrid", "tagCols": 4, "tagRows": 3, "tagSize": 0.045,
        "tagSpacing": 0.3}),
    "ArUco grid 4x3, 45 mm": board_from_dict({
        "type": "aruco_grid", "markers": [4, 3], "marker_size": 0.045,
        "marker_separation": 0.01, "dictionary": "DICT_5X5_100"}),
}
TAG_TARGETS = [name for name, b in TARGETS.items() if b.is_tag_target]
REFERENCE = {"checkerboard 9x6, 25 mm": ("saddle", "cornersubpix", "none"),
             "ChArUco 5x7, 36 mm": ("saddle", "cornersubpix", "none")}
ARMCAL = SolveOptions(refine_intrinsics=True, intrinsics_prior=FACTORY_INTRINSICS_PRIOR)


def centre_of(board) -> np.ndarray:
    """The target's centre in its board frame (midpoint of its corners' bounding box)."""
    pts = board.corner_points()
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


def random_view(rng, board, intr, distance=(0.6, 1.3), tilt_deg=45.0, centre_uv=None):
    """A T_camera_board with the target's centre at a random (or the given) pixel."""
    R = Rotation.from_euler("zxy", [rng.uniform(-180, 180), rng.uniform(-tilt_deg, tilt_deg),
                                    rng.uniform(-tilt_deg, tilt_deg)], degrees=True).as_matrix()
    if centre_uv is None:
        centre_uv = (rng.uniform(0.3, 0.7) * intr.width, rng.uniform(0.3, 0.7) * intr.height)
    ray = np.linalg.solve(intr.K, [centre_uv[0], centre_uv[1], 1.0])
    return make_T(R, ray * rng.uniform(*distance) - R @ centre_of(board))


def full_views(rng, board, n):
    """``n`` views with every corner visible (and not a single one seen edge-on)."""
    out = []
    while len(out) < n:
        T = random_view(rng, board, SIM_CAMERA)
        view = render_board(board, SIM_CAMERA, T, rng=rng, **SIM_LOOK)
        if view.visible.all():
            out.append(view)
    return out


def _radial(e: np.ndarray) -> np.ndarray:
    return np.linalg.norm(e, axis=1)


def corner_section(args) -> None:
    print("## 1. Corner accuracy per refinement (rendered, truth known)\n")
    print(f"{args.views} full views per target, sim camera 1280x720 f 1850 px, 0.6-1.3 m, tilt "
          "<= 45 deg, blur 0.7 px, noise 2 grey levels.\n")
    print("| target | refinement | corners found / visible | RMS x, y px | p95 px | max px | "
          "ms / frame |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    settings = DetectorSettings()
    for name, board in TARGETS.items():
        views = full_views(np.random.default_rng([args.seed, len(name)]), board, args.views)
        methods = REFERENCE.get(name, tuple(TAG_REFINERS))
        for method in methods:
            errs, found, seconds = [], 0, 0.0
            for v in views:
                t0 = time.perf_counter()
                if board.is_tag_target:
                    corners, ids, _, _ = find_tags(to_grey(v.image), board, settings,
                                                   refinement=method)
                else:
                    det = detect_board(v.image, board, DetectorSettings(refine=method))
                    corners, ids = (det.corners_px, det.ids) if det.found else (None, None)
                seconds += time.perf_counter() - t0
                if corners is None or len(ids) == 0:
                    continue
                found += len(ids)
                errs.append(corners - v.corners_px[ids])  # full views: every corner visible
            total = sum(int(v.visible.sum()) for v in views)
            if not errs:
                print(f"| {name} | {method} | 0 / {total} | - | - | - | "
                      f"{1e3 * seconds / len(views):.1f} |")
                continue
            e = np.concatenate(errs)
            rms = np.sqrt(np.mean(e ** 2, axis=0))
            print(f"| {name} | {method} | {found} / {total} | {rms[0]:.3f}, {rms[1]:.3f} | "
                  f"{np.percentile(_radial(e), 95):.3f} | {_radial(e).max():.3f} | "
                  f"{1e3 * seconds / len(views):.1f} |")
    print()


CONDITIONS = {
    "full view": ({}, False),
    "partial view": ({}, True),
    "uneven light": ({"light_gradient": 1.5, "exposure": 0.8}, False),
    "dark": ({"exposure": 0.3}, False),
    "blurred": ({"blur_sigma_px": 2.0}, False),
}


def detection_section(args) -> None:
    print("## 2. Detection under partial view and uneven light (default detector)\n")
    print(f"{args.views} views per target and condition (conditions in the module docstring).\n")
    print("| target | condition | views found | corners found / visible | RMS px | "
          "ms / frame |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, board in TARGETS.items():
        for cond, (look, partial) in CONDITIONS.items():
            rng = np.random.default_rng([args.seed, len(name), len(cond)])
            found_views, found, visible, errs, seconds = 0, 0, 0, [], 0.0
            for k in range(args.views):
                uv = None
                if partial:
                    side = k % 2
                    uv = ((rng.uniform(0.0, 0.08) if side == 0 else rng.uniform(0.92, 1.0))
                          * SIM_CAMERA.width, rng.uniform(0.3, 0.7) * SIM_CAMERA.height)
                T = random_view(rng, board, SIM_CAMERA, centre_uv=uv)
                view = render_board(board, SIM_CAMERA, T, rng=rng, **{**SIM_LOOK, **look})
                t0 = time.perf_counter()
                det = detect_board(view.image, board)
                seconds += time.perf_counter() - t0
                if not det.found:
                    continue
                found_views += 1
                visible += int(view.visible.sum())
                seen = view.visible[det.ids]  # a corner within 3 px of the edge has no truth
                found += int(seen.sum())
                errs.append((det.corners_px - view.corners_px[det.ids])[seen])
            e = np.concatenate(errs) if errs else np.zeros((0, 2))
            rms = f"{np.sqrt(np.mean(e ** 2)):.3f}" if len(e) else "-"
            share = f"{found} / {visible}" if found_views else "-"
            print(f"| {name} | {cond} | {found_views} / {args.views} | {share} | {rms} | "
                  f"{1e3 * seconds / args.views:.0f} |")
    print()


def _scaled(board, factor: float):
    """``board`` printed ``factor`` times its nominal size (every length)."""
    return board.scaled(board.square_size * factor)


def run_cell(seed: int, setup: str, name: str, board, frames: int, resamples: int,
             arm_error_mm: float = 1.0) -> dict:
    """One target in one cell (module docstring, section 3)."""
    nominal_factor = 1.02
    problem, truth = make_scene(seed, SceneConfig(setup=setup, n_poses=frames,
                                                  kinematic_error_mm=arm_error_mm,
                                                  focal_error=0.01,
                                                  nominal_factor=nominal_factor))
    he = truth.hand_eye
    true_board = _scaled(board, 1.0 / nominal_factor)
    shift = make_T(np.eye(3), centre_of(_scaled(CHECKER, 1 / nominal_factor))
                   - centre_of(true_board))
    Y = he.T_mount_board @ shift
    rng = np.random.default_rng([seed, 11])
    obs, t_detect = [], 0.0
    for o, T_true in zip(problem.observations, truth.T_base_tcp, strict=True):
        T_cb = T_camera_board(setup, he.T_mount_camera, T_true, Y)
        view = render_board(true_board, he.intrinsics, T_cb, rng=rng, **SIM_LOOK)
        t0 = time.perf_counter()
        det = detect_board(view.image, board)
        t_detect += time.perf_counter() - t0
        if det.found:
            obs.append(Observation(o.frame_id, o.T_base_tcp, det.ids, det.corners_px))
    row = {"seed": seed, "setup": setup, "target": name, "frames": frames,
           "detected": len(obs), "detect_ms": 1e3 * t_detect / frames}
    try:
        p = CalibrationProblem(setup, board, problem.intrinsics, tuple(obs))
        res = solve(p, ARMCAL)
        boot = bootstrap(p, res, n_resamples=resamples, seed=seed, workers=2)
    except Exception as exc:  # noqa: BLE001 -- the bench reports what failed and goes on
        return {**row, "failed": str(exc).splitlines()[0]}
    axis = boot.transforms[res.setup.camera_transform]
    X, X_true = res.hand_eye.T_mount_camera, he.T_mount_camera
    err_mm = float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1e3)
    err_deg = float(np.degrees(rotation_angle_between(X, X_true)))
    sd_mm = float(np.linalg.norm(axis.translation_std_mm))
    sd_deg = float(np.linalg.norm(axis.rotation_std_deg))
    return {**row, "used": len(res.used_frames), "err_mm": err_mm, "sd_mm": sd_mm,
            "ratio": err_mm / sd_mm, "err_deg": err_deg, "sd_deg": sd_deg,
            "ratio_rot": err_deg / sd_deg, "sigma_px": res.corner_sigma_weight_px,
            "weak": ", ".join(analyse(p, res).observability.weak_parameters) or "-"}


def cells_section(args) -> None:
    print("## 3. Hand-eye accuracy on simulated cells, every target at the same poses\n")
    print(f"{args.cells} cells per setup, {args.frames} frames each (module docstring), arm "
          f"error {args.arm_error_mm:g} mm RMS; bootstrap {args.resamples} resamples.\n")
    print("| cell | setup | target | frames found / used | camera error mm | 1-sigma mm | "
          "error / 1-sigma | rot. error deg | rot. 1-sigma deg | rot. error / 1-sigma | "
          "corner sigma px | detection ms/frame |")
    print("| --- " * 12 + "|")
    rows = []
    names = [n for n in TARGETS if n != "ChArUco 5x7, 36 mm"]
    for k in range(args.cells):
        for setup in ("eye-to-hand", "eye-in-hand"):
            seed = args.seed + k
            for name in names:
                r = run_cell(seed, setup, name, TARGETS[name], args.frames, args.resamples,
                             args.arm_error_mm)
                rows.append(r)
                if "failed" in r:
                    print(f"| {seed} | {setup} | {name} | {r['detected']} / - | failed: "
                          f"{r['failed']} |" + " |" * 7)
                    continue
                print(f"| {seed} | {setup} | {name} | {r['detected']} / {r['used']} | "
                      f"{r['err_mm']:.2f} | {r['sd_mm']:.2f} | {r['ratio']:.2f} | "
                      f"{r['err_deg']:.4f} | {r['sd_deg']:.4f} | {r['ratio_rot']:.2f} | "
                      f"{r['sigma_px']:.3f} | {r['detect_ms']:.0f} |", flush=True)
    print()
    print("| target | setup | median error mm | median 1-sigma mm | median error / 1-sigma | "
          "max error / 1-sigma | max rot. error / 1-sigma | median corner sigma px |")
    print("| --- " * 8 + "|")
    for name in names:
        for setup in ("eye-to-hand", "eye-in-hand"):
            sel = [r for r in rows if r["target"] == name and r["setup"] == setup
                   and "failed" not in r]
            if not sel:
                continue

            def col(key, sel=sel):
                return np.array([r[key] for r in sel])
            print(f"| {name} | {setup} | {np.median(col('err_mm')):.2f} | "
                  f"{np.median(col('sd_mm')):.2f} | {np.median(col('ratio')):.2f} | "
                  f"{col('ratio').max():.2f} | {col('ratio_rot').max():.2f} | "
                  f"{np.median(col('sigma_px')):.3f} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--section", choices=("corners", "detection", "cells", "all"),
                    default="all")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--cells", type=int, default=3)
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--resamples", type=int, default=30)
    ap.add_argument("--seed", type=int, default=500)
    ap.add_argument("--arm-error-mm", type=float, default=1.0,
                    help="the cells' arm kinematic error, mm RMS (0: exact kinematics)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.section in ("corners", "all"):
        corner_section(args)
    if args.section in ("detection", "all"):
        detection_section(args)
    if args.section in ("cells", "all"):
        cells_section(args)
    print(f"bench {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
