"""The two real datasets in ../shared/datasets: armcal's default solve, what it warns about, and
its held-out error beside a plain fixed-square bundle adjustment's on the same folds.

- ali2019_kuka2_eye_in_hand: 28 views, checkerboard 24x17 inner corners, 15 mm, KUKA arm,
  eye-in-hand; poses RobotPosesVec.txt (row-major 4x4 T_base_tcp per line); no intrinsics
  (estimated from the views).
- rct_abb_charuco_eye_to_hand: 16 views, ChArUco 5x7 squares, ABB arm, eye-to-hand; poses as
  x y z qx qy qz qw YAML files (converted here to the import CSV, UR rotation vectors);
  intrinsics camera_intr_calibrated.yaml (no distortion), handed in as given (factory) ones.

Held out: the detected frames are split into 5 folds once (seeded); each fold is predicted from
its reported robot poses by a solve on the other four, for armcal's default options and for a
plain bundle adjustment (robot poses exact, square size fixed at the nominal, intrinsics as
given or as estimated): RMS over every held-out corner (px).

Usage: python bench/real_datasets.py [--bootstrap N] [--out DIR] [--robot-model ur|industrial]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import yaml

from armcal.capture.workflows.offline import SolveRequest, import_images, solve_session
from armcal.capture.workflows.ui import SilentUI
from armcal.core.errors import ArmcalError
from armcal.core.transforms import T_from_quaternion, ur_pose_of
from armcal.solver.model_choice import exact_pose_options
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.validation import frame_errors

DATASETS = Path(__file__).resolve().parents[1].parent / "shared" / "datasets"
KUKA = DATASETS / "ali2019_kuka2_eye_in_hand"
ABB = DATASETS / "rct_abb_charuco_eye_to_hand"
PLAIN_FIXED = SolveOptions(cost="plain", fix_square_size=True)


def prepare_abb(work: Path) -> dict:
    """Board, intrinsics (ROS camera_info layout) and CSV poses for the ABB ChArUco set."""
    target = yaml.safe_load((ABB / "target.yaml").read_text())["target_finder"]
    board = work / "abb_board.yaml"
    board.write_text(yaml.safe_dump({
        "type": "charuco", "squares": [int(target.get("cols", 5)), int(target.get("rows", 7))],
        "square_size": 0.036195, "marker_size": 0.018256, "dictionary": "DICT_6X6_250"}))
    intr = yaml.safe_load((ABB / "camera_intr_calibrated.yaml").read_text())["intrinsics"]
    intrinsics = work / "abb_intrinsics.yaml"
    intrinsics.write_text(yaml.safe_dump({
        "image_width": 1600, "image_height": 1200,
        "camera_matrix": [intr["fx"], 0, intr["cx"], 0, intr["fy"], intr["cy"], 0, 0, 1],
        "distortion_model": "plumb_bob", "distortion_coefficients": [0, 0, 0, 0, 0]}))
    rows = ["image,x,y,z,rx,ry,rz"]
    for entry in yaml.safe_load((ABB / "cal_data.yaml").read_text()):
        p = yaml.safe_load((ABB / entry["pose"]).read_text())
        T = T_from_quaternion([p["qx"], p["qy"], p["qz"], p["qw"]], [p["x"], p["y"], p["z"]])
        rows.append(",".join([Path(entry["image"]).name, *(f"{v:.12g}" for v in ur_pose_of(T))]))
    poses = work / "abb_poses.csv"
    poses.write_text("\n".join(rows) + "\n")
    return {"board": board, "intrinsics": intrinsics, "poses": poses}


def held_out_rms(problem, options_by_name: dict, folds: int = 5, seed: int = 0) -> dict:
    """RMS held-out corner error (px) per estimator over the same folds of every frame."""
    n = len(problem.observations)
    order = np.random.default_rng(seed).permutation(n)
    fold_of = {int(j): k % folds for k, j in enumerate(order)}
    out = {}
    for name, options in options_by_name.items():
        sq = []
        for fold in range(folds):
            train = [i for i in range(n) if fold_of[i] != fold]
            test = [i for i in range(n) if fold_of[i] == fold]
            try:
                fit = solve(problem.subset(train), options)
            except ArmcalError:
                continue
            for i in test:
                _, e_px, _ = frame_errors(fit.hand_eye, problem.board, problem.observations[i])
                sq.append(e_px ** 2)
        out[name] = float(np.sqrt(np.mean(np.concatenate(sq)))) if sq else float("nan")
    return out


def report(label: str, session: Path, request: SolveRequest, out: Path) -> list[str]:
    outcome = solve_session(session, dataclasses.replace(request, out=out), SilentUI())
    cal = outcome.calibration
    he, unc = cal.hand_eye, cal.uncertainty
    name = he.setup.camera_transform
    t = he.T_mount_camera[:3, 3] * 1000
    std = unc.transforms[name].translation_std_mm if unc is not None else [np.nan] * 3
    nominal = cal.nominal_square_size_mm
    problem = outcome.problem.problem
    free_options = request.options(outcome.problem.intrinsics_source == "estimated")
    chosen_options = dataclasses.replace(outcome.fit.options, cost=free_options.cost)
    held = held_out_rms(problem, {"armcal": chosen_options,
                                  "armcal_free": free_options,
                                  "armcal_reported": exact_pose_options(chosen_options),
                                  "plain": PLAIN_FIXED})
    held_request = dataclasses.replace(request, fix_square_size=True, refine_intrinsics=False,
                                       n_bootstrap=0, write=False)
    held_cal = solve_session(session, held_request, SilentUI()).calibration
    d = (he.T_mount_camera[:3, 3] - held_cal.hand_eye.T_mount_camera[:3, 3]) * 1000
    sigmas = float(np.max(np.abs(d) / np.asarray(std)))
    chosen = cal.solver.robot_pose_model
    model = {"chosen": "pose corrections (not compared)"} if chosen is None else vars(chosen)
    robot = cal.robot_error
    lines = [f"{label}:",
             f"  {name} t = ({', '.join(f'{v:.1f}' for v in t)}) mm "
             f"+- ({', '.join(f'{v:.2f}' for v in std)}) mm",
             f"  square size {he.square_size * 1000:.4f} mm vs nominal {nominal:.4f} mm "
             f"({he.square_size * 1000 / nominal - 1:+.2%}), +- "
             f"{unc.square_size_std_mm if unc else float('nan'):.4f} mm",
             f"  arm pose error estimated {robot.translation_mm:.3f} mm / "
             f"{robot.rotation_deg:.4f} deg per axis" if robot else "  (robot poses exact)",
             f"  RMS in sample {cal.residuals.rms_px:.3f} px; frames used "
             f"{len(cal.frames.used)} of {len(problem.observations)}",
             f"  robot pose model chosen: {model['chosen']}; the file's cross-validation "
             f"{cal.cross_validation.held_out_rms_px:.3f} px held out"
             if cal.cross_validation else "  (no cross-validation)",
             f"  held out (the same 5 folds of every frame): armcal with pose corrections "
             f"{held['armcal']:.3f} px (every group free: {held['armcal_free']:.3f} px), "
             f"armcal with the poses as reported {held['armcal_reported']:.3f} px, plain "
             f"fixed-square BA {held['plain']:.3f} px",
             f"  intrinsics: {cal.intrinsics_source}",
             f"  default vs priors held (square fixed, intrinsics held): camera "
             f"{np.linalg.norm(d):.2f} mm apart, {sigmas:.2f} sigma on the worst axis"]
    lines += [f"  {d.quantity}: {d.decision} ({d.reason})" for d in cal.prior_decisions]
    lines.append(f"  verdict: {cal.verdict.status}" if cal.verdict else "  (no verdict)")
    lines += [f"  warning: {w}" for w in cal.warnings]
    lines += [f"  rejected: {n.frame}: {n.reason}" for n in cal.frames.rejected]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bootstrap", type=int, default=100)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--robot-model", default="ur")
    args = parser.parse_args()
    if not DATASETS.is_dir():
        raise SystemExit(f"{DATASETS} not found: the datasets live beside the repository")
    work = args.out or Path(tempfile.mkdtemp(prefix="armcal-real-"))
    work.mkdir(parents=True, exist_ok=True)
    request = SolveRequest(n_bootstrap=args.bootstrap, robot_model=args.robot_model)
    lines = []
    kuka_board = work / "kuka_board.yaml"
    kuka_board.write_text("type: checkerboard\ninner_corners: [24, 17]\nsquare_size: 0.015\n")
    kuka = work / "kuka"
    if not kuka.exists():
        import_images(KUKA / "images", KUKA / "RobotPosesVec.txt", kuka_board, kuka,
                      setup="eye-in-hand")
    lines += report("KUKA eye-in-hand (28 views, intrinsics estimated)", kuka, request,
                    work / "kuka.yaml")
    files = prepare_abb(work)
    abb = work / "abb"
    if not abb.exists():
        import_images(ABB / "images", files["poses"], files["board"], abb,
                      intrinsics_file=files["intrinsics"])
    lines += report("ABB ChArUco eye-to-hand (16 views, intrinsics given)", abb, request,
                    work / "abb.yaml")
    print("\n".join(lines))
    print(f"(sessions and calibrations in {work})")


if __name__ == "__main__":
    main()
