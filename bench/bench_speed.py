"""Speed of the offline pipeline against plain OpenCV, and how it grows with the frames.

Sessions are rendered from the built-in simulated cell (1280x720, 9x6 board, the arm's 1.5 mm
kinematic error, factory intrinsics) into an images folder and a pose CSV, as a user would bring
them. Tables:

1. The 25-frame pipeline, same frames, same run: armcal (import + detect + default solve: 100
   bootstrap resamples, 5-fold cross-validation of both robot pose models) against plain OpenCV
   (decode, ``findChessboardCorners`` + ``cornerSubPix``, ``solvePnP``, the seven closed forms of
   ``calibrateHandEye`` / ``calibrateRobotWorldHandEye``, and a plain bundle adjustment of both
   transforms with ``scipy.optimize.least_squares`` and ``cv2.projectPoints``).
2. Detection per frame on decoded images: armcal's cascade against classic + ``cornerSubPix``,
   with the corner error against the rendered truth.
3. Solve time and peak memory at 25, 100 and 400 frames (synthetic problems, each in a fresh
   process), for the default solve (robot error estimated) and with the robot error fixed, with
   the fitted growth exponent.
4. 400 frames end to end through the CLI (``armcal import`` + ``armcal solve``), wall and peak
   memory of each process.
5. ``armcal --help`` wall time.

Every measured process, armcal's and the baseline's alike, runs with ``OPENBLAS_NUM_THREADS=1``:
the environment armcal's commands give themselves (:mod:`armcal.capture.cli`); the baseline's
times are the same without it (0.34 s either way, measured).

Run: ``python bench/bench_speed.py [--repeats 3] [--skip-400]``. Wall times on a shared 2-core
machine move with the load (printed); ratios from one run matter more than seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from armcal.capture.guided.planner import PlanSettings, plan_poses
from armcal.capture.store.cell_config import builtin_config_path, load_cell_config
from armcal.capture.store.yaml_io import save_intrinsics
from armcal.core.transforms import make_T, ur_pose_of
from armcal.drivers.sim.kinematic_error import KinematicErrorField
from armcal.drivers.sim.render import render_board

CFG = load_cell_config(builtin_config_path())
CLASSIC = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


def render_folder(folder: Path, n: int, seed: int = 0) -> list[np.ndarray]:
    """``folder/images/NNNN.png``, ``poses.csv``, ``board.yaml``, ``intrinsics.yaml``; returns
    the (n, 2) true corner pixels per frame."""
    truth = CFG.truth
    poses, k = [], 0
    while len(poses) < n:
        plan = plan_poses(truth.hand_eye, CFG.board, CFG.robot.start_pose, CFG.robot.limits,
                          PlanSettings(n_poses=min(n - len(poses), 100), seed=seed + k))
        poses += [p.T_base_tcp for p in plan.poses][:n - len(poses)]
        k += 1
    arm = KinematicErrorField(1.5, seed, make_T(np.eye(3), [0.0, 0.0, 0.05]), poses[0])
    rng = np.random.default_rng(seed)
    board_true = truth.true_board(CFG.board)
    (folder / "images").mkdir(parents=True)
    rows, corners = ["image,x,y,z,rx,ry,rz"], []
    for i, T in enumerate(poses):
        view = render_board(board_true, truth.intrinsics,
                            truth.T_camera_board(T @ arm.error(T)), blur_sigma_px=0.7,
                            noise_std=2.0, light_gradient=0.15, rng=rng)
        cv2.imwrite(str(folder / "images" / f"{i:04d}.png"), view.image)
        rows.append(",".join([f"{i:04d}.png", *(repr(float(v)) for v in ur_pose_of(T))]))
        corners.append(view.corners_px)
    (folder / "poses.csv").write_text("\n".join(rows) + "\n")
    (folder / "board.yaml").write_text(yaml.safe_dump(CFG.board.to_dict()))
    save_intrinsics(folder / "intrinsics.yaml", CFG.intrinsics)
    return corners


#: Runs a command and prints the largest resident set of it and its waited-for descendants.
PEAK = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
        "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")


def armcal(*args, timeout: float = 1800) -> tuple[float, float]:
    """(wall s, peak RSS MB) of ``armcal ARGS`` in a fresh process (a wrapper process reads
    the peak of that process alone)."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", PEAK, sys.executable, "-m", "armcal",
                          *map(str, args)], check=True, capture_output=True, text=True,
                         timeout=timeout)
    wall = time.perf_counter() - start
    return wall, int(out.stdout.split()[-1]) / 1024


def armcal_pipeline(folder: Path, work: Path) -> dict:
    """``armcal import`` then ``armcal solve`` (which detects) with the defaults: wall s of
    each process, and the work inside one fresh process after its imports."""
    session = work / "session"
    shutil.rmtree(session, ignore_errors=True)
    t_import, _ = armcal("import", folder / "images", "--poses", folder / "poses.csv", "--board",
                         folder / "board.yaml", "--intrinsics", folder / "intrinsics.yaml",
                         "--out", session)
    t_solve, _ = armcal("solve", session)
    shutil.rmtree(session, ignore_errors=True)
    out = subprocess.run([sys.executable, "-c", IN_PROCESS, str(folder), str(session)],
                         check=True, capture_output=True, text=True)
    work_s = json.loads(out.stdout.strip().splitlines()[-1])
    return {"import": t_import, "solve": t_solve, "total": t_import + t_solve, **work_s}


#: The same pipeline through the library in one process, timed after the imports.
IN_PROCESS = """
import json, sys, time
from pathlib import Path
from armcal.capture.workflows.importing import import_images
from armcal.capture.workflows.offline import SolveRequest, solve_session
from armcal.capture.store.calibration_file import save_calibration
folder, session = Path(sys.argv[1]), Path(sys.argv[2])
t = time.perf_counter()
import_images(folder / "images", folder / "poses.csv", folder / "board.yaml", session,
              intrinsics_file=folder / "intrinsics.yaml")
t_import = time.perf_counter() - t
outcome = solve_session(session, SolveRequest())
save_calibration(session / "calibration.yaml", outcome.calibration)
print(json.dumps({"work_import": t_import, "work_total": time.perf_counter() - t}))
"""


def plain_opencv(folder: Path) -> dict:
    """The plain OpenCV pipeline on the same folder (in a fresh process, as armcal's)."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, str(Path(__file__).with_name("plain_opencv.py")),
                          str(folder)], check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    return {"total": wall, **json.loads(out.stdout.strip().splitlines()[-1])}


def detection_table(folder: Path, truth_px: list[np.ndarray], n: int = 25) -> list[str]:
    from armcal.solver.detection.cascade import detect_board

    images = [cv2.imread(str(folder / "images" / f"{i:04d}.png"), cv2.IMREAD_GRAYSCALE)
              for i in range(n)]
    runs = (("armcal cascade (default)", lambda im: _detection_of(detect_board(im, CFG.board))),
            ("classic + cornerSubPix", _classic))
    for _, run in runs:
        for im in images[:3]:
            run(im)                                    # warm-up
    # the two detectors interleaved frame by frame, 3 rounds: a drift in the machine's speed
    # (load, clock) touches both alike
    times = {name: [] for name, _ in runs}
    results = {name: [] for name, _ in runs}
    for round_ in range(3):
        for im in images:
            for name, run in runs:
                t = time.perf_counter()
                px = run(im)
                times[name].append(time.perf_counter() - t)
                if round_ == 0:
                    results[name].append(px)
    rows = []
    for name, _ in runs:
        errors, found = [], 0
        for px, truth in zip(results[name], truth_px, strict=False):
            if px is not None:
                found += 1
                # the classic detector's corner order may start at either end of the board
                errors.append(min(px - truth, px[::-1] - truth,
                                  key=lambda e: float(np.sum(e ** 2))))
        e = np.concatenate(errors)
        rows.append(f"| {name} | {statistics.median(times[name]) * 1e3:.1f} | "
                    f"{np.sqrt(np.mean(e ** 2)):.4f} | {np.abs(e).max():.3f} | {found}/{n} |")
    return rows


def _classic(im: np.ndarray):
    ok, c = cv2.findChessboardCorners(im, CFG.board.inner_corners, flags=CLASSIC)
    if not ok:
        return None
    return cv2.cornerSubPix(im, c, (5, 5), (-1, -1), SUBPIX).reshape(-1, 2).astype(float)


def _detection_of(armcal_out):
    det = armcal_out
    if not det.found:
        return None
    return det.corners_px[np.argsort(det.ids)]


SCALING = """
import json, resource, sys, time
import numpy as np
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap
from armcal.solver.model_choice import choose_pose_model
from armcal.solver.prior_choice import hold_or_refine
n, estimate = int(sys.argv[1]), sys.argv[2] == "1"
problem, _ = make_scene(7, SceneConfig(n_poses=n, kinematic_error_mm=1.5, focal_error=0.01,
                                       robot_sigma_translation_m=0, robot_sigma_rotation_rad=0))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
result = solve(problem, SolveOptions(estimate_robot_sigma=estimate))
t_solve = time.perf_counter() - t
held = hold_or_refine(problem, result, folds=5)
choice = choose_pose_model(problem, held.fit, folds=5)
t_cv = time.perf_counter() - t - t_solve
bootstrap(choice.problem, choice.fit, n_resamples=100, workers=2)
t_boot = time.perf_counter() - t - t_solve - t_cv
print(json.dumps({"solve": t_solve, "cv": t_cv, "boot": t_boot,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "base_mb": base / 1024}))
"""


def scaling_table(sizes=(25, 100, 400)) -> list[str]:
    rows = []
    for estimate in (True, False):
        times, peaks = [], []
        for n in sizes:
            out = subprocess.run([sys.executable, "-c", SCALING, str(n), str(int(estimate))],
                                 check=True, capture_output=True, text=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            total = r["solve"] + r["cv"] + r["boot"]
            times.append(total)
            peaks.append(r["peak_mb"])
            rows.append(f"| {'estimated' if estimate else 'fixed'} | {n} | {r['solve']:.2f} | "
                        f"{r['cv']:.2f} | {r['boot']:.2f} | {total:.2f} | {r['peak_mb']:.0f} "
                        f"({r['base_mb']:.0f} before the solve) |")
        slope = np.polyfit(np.log(sizes), np.log(times), 1)[0]
        rows.append(f"| {'estimated' if estimate else 'fixed'} | growth exponent | | | | "
                    f"{slope:.2f} | |")
    return rows


def help_time(repeats: int = 7) -> float:
    exe = shutil.which("armcal") or "armcal"
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([exe, "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-400", action="store_true")
    args = ap.parse_args()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"     # for every process started from here
    work = Path(tempfile.mkdtemp(prefix="armcal-speed-"))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; work in {work}\n")
    folder25 = work / "f25"
    truth_px = render_folder(folder25, 25)

    print("## 25-frame pipeline (median of", args.repeats, "runs, wall s)\n")
    print("| pipeline | processes, wall | the work after the imports |")
    print("|---|---|---|")
    runs = [armcal_pipeline(folder25, work / "a25") for _ in range(args.repeats)]
    plain = [plain_opencv(folder25) for _ in range(args.repeats)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    pmed = {k: statistics.median(r[k] for r in plain) for k in plain[0]}
    plain_work = pmed["detect"] + pmed["solve"]
    print(f"| armcal: import + solve (detect, solve, 100 bootstraps, 5-fold CV of both pose "
          f"models) | {med['import']:.2f} + {med['solve']:.2f} = {med['total']:.2f} | "
          f"{med['work_total']:.2f} (import {med['work_import']:.2f}) |")
    print(f"| plain OpenCV: detect + 7 closed forms + plain BA | {pmed['total']:.2f} | "
          f"{plain_work:.2f} (detect {pmed['detect']:.2f}) |")
    print(f"\narmcal / plain: {med['total'] / pmed['total']:.2f}x as processes, "
          f"{med['work_total'] / plain_work:.2f}x for the work\n")

    print("## detection per 1280x720 frame (25 frames, decoded)\n")
    print("| detector | median ms | corner RMS px | max px | found |")
    print("|---|---|---|---|---|")
    print("\n".join(detection_table(folder25, truth_px)))

    print("\n## solve time (s) and peak memory vs frames (synthetic, fresh process each)\n")
    print("| robot error | frames | solve | CV (both models) | bootstrap 100 | total | "
          "peak MB |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(scaling_table()))

    if not args.skip_400:
        folder400 = work / "f400"
        render_folder(folder400, 400, seed=1)
        session = work / "s400"
        t_import, m_import = armcal("import", folder400 / "images", "--poses",
                                    folder400 / "poses.csv", "--board",
                                    folder400 / "board.yaml", "--intrinsics",
                                    folder400 / "intrinsics.yaml", "--out", session)
        t_solve, m_solve = armcal("solve", session)
        print("\n## 400 frames end to end (CLI)\n")
        print("| step | wall s | peak MB |")
        print("|---|---|---|")
        print(f"| import | {t_import:.1f} | {m_import:.0f} |")
        print(f"| solve (detect + solve + error bars + CV) | {t_solve:.1f} | {m_solve:.0f} |")
        print(f"| total | {t_import + t_solve:.1f} | {max(m_import, m_solve):.0f} |")

    print(f"\n`armcal --help`: {help_time():.3f} s (median of 7)")
    print(f"\nload average after {os.getloadavg()[0]:.2f}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
