"""Intrinsics estimation on rendered views with known K / distortion, on the KUKA dataset, and the
ROS camera_info mapping."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcal.core.errors import DegenerateDataError, InputError
from armcal.solver.board import BoardSpec
from armcal.solver.camera_model import Intrinsics, project_points
from armcal.solver.detection.cascade import detect_board
from armcal.solver.detection.types import Detection
from armcal.solver.intrinsics import (
    calibrate_until_converged,
    coverage_of,
    estimate_intrinsics,
    intrinsics_from_dict,
    intrinsics_to_dict,
)


def _random_views(board, camera, pose, render, n, seed):
    """n rendered views spread over the image, tilted up to 35 deg, every 5th turned ~180 deg."""
    rng = np.random.default_rng(seed)
    views = []
    for i in range(n):
        T = pose(board, roll_deg=rng.uniform(-40, 40) + (180 if i % 5 == 0 else 0),
                 tilt_x_deg=rng.uniform(-35, 35), tilt_y_deg=rng.uniform(-35, 35),
                 distance=rng.uniform(0.35, 0.55),
                 offset=(rng.uniform(-0.09, 0.09), rng.uniform(-0.06, 0.06)))
        views.append(render(board, camera, T, seed=seed * 100 + i))
    return views


@pytest.fixture(scope="module")
def vga_board():
    return BoardSpec("checkerboard", (9, 6), 0.025)


@pytest.fixture(scope="module")
def vga_estimate(vga_board, camera_vga, pose, render):
    views = _random_views(vga_board, camera_vga, pose, render, 15, seed=7)
    detections = [detect_board(v.image, vga_board) for v in views]
    return views, detections, estimate_intrinsics(detections, vga_board, (640, 480))


def test_recovers_known_intrinsics(vga_estimate, camera_vga):
    views, detections, est = vga_estimate
    intr = est.intrinsics
    assert sum(d.found for d in detections) >= 14
    assert len(est.used_frames) == sum(d.found for d in detections)
    truth = {"fx": camera_vga.K[0, 0], "fy": camera_vga.K[1, 1], "cx": camera_vga.K[0, 2],
             "cy": camera_vga.K[1, 2], "k1": camera_vga.dist[0], "k2": camera_vga.dist[1]}
    got = {"fx": intr.K[0, 0], "fy": intr.K[1, 1], "cx": intr.K[0, 2], "cy": intr.K[1, 2],
           "k1": intr.dist[0], "k2": intr.dist[1]}
    for name, value in truth.items():
        # OpenCV's std treats corner errors as independent; over 5 seeds of this scene the
        # error reached 2.3 std (some of the renderer's and detector's error is shared along a
        # board edge), so 4 std. The std of fx is ~0.07 px (0.013 %).
        assert abs(got[name] - value) < 4 * intr.std[name], (name, got[name], value, intr.std)
    assert 0 < intr.std["fx"] < 0.2 and intr.std["k3"] == 0.0  # k3 held at 0 by default
    assert intr.dist[4] == 0.0
    # corner RMS ~0.012 px per axis (test_detection) gives ~0.017 px RMS reprojection
    assert 0.005 < intr.rms_px < 0.04
    assert est.per_frame_rms_px.shape == (len(est.used_frames),)
    assert np.all(est.per_frame_rms_px < 0.1)
    assert est.warnings == ()
    assert est.coverage >= 0.5 and est.tilt_spread_deg > 20


def test_board_poses_match_the_truth(vga_estimate, vga_board, camera_vga, pose):
    views, detections, est = vga_estimate
    for i, T in zip(est.used_frames, est.T_camera_board, strict=True):
        points_camera = vga_board.corner_points() @ T[:3, :3].T + T[:3, 3]
        px = project_points(points_camera, est.intrinsics)
        # the fitted pose and camera reproject onto the TRUE corners (not the detected ones)
        # to better than 0.05 px (measured ~0.01 px); a transposed pose would be pixels off
        assert np.sqrt(np.mean((px - views[i].corners_px) ** 2)) < 0.05


def test_free_k3(vga_estimate, vga_board):
    _, detections, _ = vga_estimate
    est = estimate_intrinsics(detections, vga_board, (640, 480), fix_k3=False)
    assert est.intrinsics.std["k3"] > 0
    assert abs(est.intrinsics.dist[4]) < 5 * est.intrinsics.std["k3"]  # truth k3 = 0


def test_weak_data_warns(vga_board, camera_vga, pose, render):
    # 5 near fronto-parallel views in the image centre
    views = [render(vga_board, camera_vga, pose(vga_board, roll_deg=r, tilt_x_deg=3 * k,
                                                distance=0.6), seed=k)
             for k, r in enumerate((0, 10, -10, 20, 5))]
    dets = [detect_board(v.image, vga_board) for v in views]
    est = estimate_intrinsics(dets, vga_board, (640, 480))
    text = " | ".join(est.warnings)
    assert "only 5 usable frames" in text
    assert "cover" in text and est.coverage < 0.5
    assert "orientations span only" in text and est.tilt_spread_deg < 20


def test_too_few_frames_is_degenerate(vga_estimate, vga_board):
    _, detections, _ = vga_estimate
    not_found = Detection(False, reason="no board")
    with pytest.raises(DegenerateDataError, match="at least 3 frames.*got 2 of 4"):
        estimate_intrinsics([detections[0], not_found, detections[1], not_found], vga_board,
                            (640, 480))
    with pytest.raises(InputError, match="image_size"):
        estimate_intrinsics(detections, vga_board, (0, 480))


def test_coverage_grid():
    assert coverage_of([np.array([[0.0, 0.0]])], (100, 100)) == pytest.approx(0.01)
    xs, ys = np.meshgrid(np.arange(5, 100, 10.0), np.arange(5, 50, 10.0))
    half = np.column_stack([xs.ravel(), ys.ravel()])
    assert coverage_of([half], (100, 100)) == pytest.approx(0.5)


# --- convergence (issue 22: the method's example stopped at a 100-iteration cap) --------------

#: A wide-angle 1024x768 camera like the method's example (ZacharyTaylor/Camera-to-Arm-
#: Calibration, "Example Data": fx 581, k1 -0.32 when converged).
WIDE_K = np.array([[580.0, 0.0, 507.0], [0.0, 584.0, 413.0], [0.0, 0.0, 1.0]])
WIDE_DIST = np.array([-0.32, 0.082, 0.0004, 0.002, 0.0])
WIDE_SIZE = (1024, 768)
SMALL_BOARD = BoardSpec("checkerboard", (9, 6), 0.0136)


def _far_small_boards(seed: int = 1, n: int = 10) -> list[Detection]:
    """n views of the example's small board (9x6, 13.6 mm) 0.8-1.2 m from the wide camera
    (about 50-90 px across, 17 % of the image covered), tilted up to 50 deg, anywhere in the
    image, corners projected exactly plus 0.1 px noise. From OpenCV's start (no distortion,
    principal point at the centre) a single 100-iteration ``calibrateCamera`` stops with fx
    1057 px (seed 1; 3 of 8 seeds stop more than 20 % off)."""
    import cv2
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    pts = SMALL_BOARD.corner_points()
    dets = []
    while len(dets) < n:
        R = Rotation.from_euler("zxy", [rng.uniform(-180, 180), rng.uniform(-50, 50),
                                        rng.uniform(-50, 50)], degrees=True).as_matrix()
        ray = np.linalg.solve(WIDE_K, [rng.uniform(100, 924), rng.uniform(80, 690), 1.0])
        t = ray * rng.uniform(0.8, 1.2) - R @ pts.mean(axis=0)
        px = cv2.projectPoints(pts, cv2.Rodrigues(R)[0], t, WIDE_K, WIDE_DIST)[0].reshape(-1, 2)
        if px.min() < 5 or px[:, 0].max() > WIDE_SIZE[0] - 5 or px[:, 1].max() > WIDE_SIZE[1] - 5:
            continue
        dets.append(Detection(True, px + rng.normal(0.0, 0.1, px.shape), np.arange(len(pts))))
    return dets


def test_a_far_start_is_iterated_to_the_minimum():
    """The regression of the method's example, synthetic: one capped call stops half-way; the
    estimate goes on until a Gauss-Newton step moves nothing, and lands on the truth."""
    import cv2

    dets = _far_small_boards()
    pts = SMALL_BOARD.corner_points().astype(np.float32)
    capped = cv2.calibrateCamera([pts] * len(dets),
                                 [d.corners_px.astype(np.float32).reshape(-1, 1, 2) for d in dets],
                                 WIDE_SIZE, None, None, flags=cv2.CALIB_FIX_K3,
                                 criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100,
                                           1e-12))
    assert capped[1][0, 0] > 1.3 * WIDE_K[0, 0]  # the scene does what it is for (1057 px)
    est = estimate_intrinsics(dets, SMALL_BOARD, WIDE_SIZE)
    intr = est.intrinsics
    assert est.converged and est.iterations > 100  # measured: 3 rounds of 100
    assert est.last_change_px < 0.1
    assert not any("converge" in w for w in est.warnings)
    got = np.r_[intr.K[0, 0], intr.K[1, 1], intr.K[0, 2], intr.K[1, 2], intr.dist[:2]]
    truth = np.r_[WIDE_K[0, 0], WIDE_K[1, 1], WIDE_K[0, 2], WIDE_K[1, 2], WIDE_DIST[:2]]
    for name, g, t in zip(("fx", "fy", "cx", "cy", "k1", "k2"), got, truth, strict=True):
        assert abs(g - t) < 3 * intr.std[name], (name, g, t, intr.std[name])


def test_not_converged_is_reported(monkeypatch):
    """With the total cap at one round the same scene has not converged: the estimate says so,
    in a field and in a warning naming the iterations and the step still pending."""
    import armcal.solver.intrinsics as intrinsics

    monkeypatch.setattr(intrinsics, "MAX_ITERATIONS", 100)
    est = estimate_intrinsics(_far_small_boards(), SMALL_BOARD, WIDE_SIZE)
    assert not est.converged and est.iterations == 100 and est.last_change_px > 1.0
    [line] = [w for w in est.warnings if "converge" in w]
    assert line.startswith("the fit did not converge: after 100 Levenberg-Marquardt iterations "
                           "(1 round of 100) a Gauss-Newton step from the answer would still "
                           "move ")
    assert f"fx {est.intrinsics.K[0, 0]:.1f} px" in line


def test_rounds_resume_and_stop_when_nothing_moves():
    """The loop itself: rounds of 20 iterations reach the same minimum as rounds of 100 (each
    resumes from the last), in more rounds; an allowance the scene needs more than fails."""
    import cv2

    dets = _far_small_boards()
    obj = [SMALL_BOARD.corner_points().astype(np.float32)] * len(dets)
    img = [d.corners_px.astype(np.float32).reshape(-1, 1, 2) for d in dets]
    big = calibrate_until_converged(obj, img, WIDE_SIZE)
    small = calibrate_until_converged(obj, img, WIDE_SIZE, round_iterations=20)
    assert big.converged and small.converged and small.rounds > big.rounds >= 2
    np.testing.assert_allclose(small.K, big.K, atol=1e-2)
    np.testing.assert_allclose(small.dist, big.dist, atol=1e-5)
    short = calibrate_until_converged(obj, img, WIDE_SIZE, round_iterations=20,
                                      max_iterations=40)
    assert not short.converged and short.rounds == 2 and short.iterations == 40
    assert short.last_change_px > 1.0 and short.worst in ("fx", "fy", "cx", "cy", "k1", "k2",
                                                           "p1", "p2")
    # a converged answer stays put: resumed once more it moves by ~1e-6 px
    again = cv2.calibrateCamera(obj, img, WIDE_SIZE, big.K.copy(), big.dist.copy(),
                                flags=cv2.CALIB_FIX_K3 | cv2.CALIB_USE_INTRINSIC_GUESS,
                                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100,
                                          1e-12))
    np.testing.assert_allclose(again[1], big.K, atol=1e-3)


def test_std_and_residuals_are_opencvs(vga_estimate, vga_board):
    """The std (Schur complement, no dense inverse) equal calibrateCameraExtended's, and so do
    the RMS and the per-view errors, with k3 held and free."""
    import cv2

    _, detections, _ = vga_estimate
    found = [d for d in detections if d.found]
    obj = [vga_board.corner_points()[d.ids].astype(np.float32) for d in found]
    img = [d.corners_px.astype(np.float32).reshape(-1, 1, 2) for d in found]
    for fix_k3 in (True, False):
        run = calibrate_until_converged(obj, img, (640, 480), fix_k3=fix_k3)
        flags = (cv2.CALIB_FIX_K3 if fix_k3 else 0) | cv2.CALIB_USE_INTRINSIC_GUESS
        rms, K, _, _, _, std, _, per_view = cv2.calibrateCameraExtended(
            obj, img, (640, 480), run.K.copy(), run.dist.copy(), flags=flags,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12))
        np.testing.assert_allclose(K, run.K, atol=1e-4)
        np.testing.assert_allclose(run.std, std.reshape(-1)[:9], rtol=1e-3, atol=1e-12)
        assert (run.std[8] == 0.0) == fix_k3
        assert run.rms_px == pytest.approx(rms, rel=1e-6)
        np.testing.assert_allclose(run.per_view_rms_px, per_view.reshape(-1), rtol=1e-5)


def test_kuka_intrinsics_fit_the_real_corners(kuka_detections, kuka_board):
    """The dataset's README: calibrateCamera on these 28 views gives RMS 0.074 px and
    fx 1056.28, fy 1056.41, cx 958.79, cy 586.95 (with a free k3)."""
    _, dets = kuka_detections
    est = estimate_intrinsics(dets, kuka_board, (1920, 1200), fix_k3=False)
    intr = est.intrinsics
    assert len(est.used_frames) == 28
    # measured 0.076 px with the saddle refinement (README: 0.074 with SB + ACCURACY); SB's raw
    # corners give 0.082 px and cornerSubPix 0.151 px on these images
    assert intr.rms_px < 0.08
    # within 1 px of the README's fit (its detector differs; std of fx here ~0.3 px)
    np.testing.assert_allclose([intr.K[0, 0], intr.K[1, 1], intr.K[0, 2], intr.K[1, 2]],
                               [1056.28, 1056.41, 958.79, 586.95], atol=1.0)


# --- ROS camera_info mapping ---------------------------------------------------------------------

def _intr():
    K = np.array([[900.5, 0.0, 640.2], [0.0, 901.5, 360.7], [0.0, 0.0, 1.0]])
    return Intrinsics(1280, 720, K, np.array([-0.1, 0.02, 0.001, -0.002, 0.003]), rms_px=0.12,
                      std={"fx": 0.3, "fy": 0.31})


def test_ros_dict_round_trip():
    intr = _intr()
    d = json.loads(json.dumps(intrinsics_to_dict(intr)))
    assert d["distortion_model"] == "plumb_bob"
    assert d["camera_matrix"]["rows"] == 3 and len(d["camera_matrix"]["data"]) == 9
    assert d["distortion_coefficients"]["cols"] == 5
    assert len(d["projection_matrix"]["data"]) == 12
    back = intrinsics_from_dict(d, "cam.yaml")
    np.testing.assert_array_equal(back.K, intr.K)
    np.testing.assert_array_equal(back.dist, intr.dist)
    assert (back.width, back.height, back.rms_px, back.std) == (1280, 720, 0.12, intr.std)


def test_ros_dict_accepts_plain_lists():
    d = {"image_width": 640, "image_height": 480,
         "camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
         "distortion_coefficients": [0.1, -0.05, 0, 0]}
    intr = intrinsics_from_dict(d, "cam.yaml")
    assert intr.K[0, 0] == 500 and intr.dist.tolist() == [0.1, -0.05, 0, 0]
    d["camera_matrix"] = [500, 0, 320, 0, 500, 240, 0, 0, 1]
    d["distortion_model"] = "plumb_bob"
    assert intrinsics_from_dict(d, "cam.yaml").K[1, 2] == 240


@pytest.mark.parametrize("change, key", [
    ({"image_width": "640"}, "image_width"),
    ({"image_height": 0}, "image_height"),
    ({"camera_matrix": {"rows": 3, "cols": 3, "data": [1, 2, 3]}}, "camera_matrix"),
    ({"camera_matrix": {"rows": 3, "data": [1] * 9}}, "camera_matrix"),
    ({"camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 2]]}, "camera_matrix"),
    ({"camera_matrix": [[-5, 0, 320], [0, 500, 240], [0, 0, 1]]}, "camera_matrix"),
    ({"camera_matrix": [500, 0, 320, 0, "x", 240, 0, 0, 1]}, "camera_matrix"),
    ({"distortion_coefficients": [0.1, 0.2, 0.3]}, "distortion_coefficients"),
    ({"distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.1] * 4}},
     "distortion_coefficients"),
    ({"distortion_model": "equidistant"}, "distortion_model"),
    ({"camera_matrix": 5}, "camera_matrix"),
])
def test_ros_dict_errors_name_the_source_and_key(change, key):
    d = {"image_width": 640, "image_height": 480,
         "camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
         "distortion_coefficients": [0.1, -0.05, 0, 0, 0], **change}
    with pytest.raises(InputError, match=f"^cams/left.yaml: .*'{key}'"):
        intrinsics_from_dict(d, "cams/left.yaml")


def test_ros_dict_missing_key_and_not_a_mapping():
    with pytest.raises(InputError, match="cam.yaml: missing 'camera_matrix'"):
        intrinsics_from_dict({"image_width": 1, "image_height": 1}, "cam.yaml")
    with pytest.raises(InputError, match="cam.yaml: expected a camera_info mapping"):
        intrinsics_from_dict([1, 2], "cam.yaml")
