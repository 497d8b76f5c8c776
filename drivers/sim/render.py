"""Physically plain rendering of a calibration board through a pinhole camera with OpenCV
distortion, for tests and for the simulated camera.

How a frame is made. The geometry (distortion, ray-plane intersection) is exact up to float32
rounding (~1e-4 px); the only approximation is the finite number of samples per pixel.

1. Supersampled grid: output pixel ``(u, v)`` (pixel (0, 0) is the CENTRE of the top-left pixel)
   covers ``[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]`` and gets ``ss = supersample`` by ``ss``
   samples, sample (i, j) at ``u - 0.5 + (i + (j + 0.5) / ss) / ss``,
   ``v - 0.5 + (j + (i + 0.5) / ss) / ss``: a sheared ("n-rooks") grid whose ss*ss samples take
   ss*ss distinct x and y offsets, point-symmetric about the pixel centre. Its block average
   (step 3) is centred on the pixel centre, so corner positions are unbiased, and an edge
   parallel to a pixel axis is resolved to 1 / ss**2 px instead of 1 / ss (measured on a board
   tilted 40 deg about x at ss = 4, cornerSubPix on the result: corner RMS error 0.10 px with a
   square grid, 0.04 px with this one).
2. Every sample pixel is undistorted (``cv2.undistortPoints`` iterated to convergence) to a ray,
   the ray is intersected with the board plane (a homography from normalised image coordinates
   to the board frame, with the sign of the depth kept so that the half-space behind the camera
   is never drawn), and the board texture (drivers/sim/board_texture.py) is looked up there.
   The rays depend only on the intrinsics and ``supersample``, so they are cached (two float32
   planes of ``W * H * supersample**2`` values: 118 MB for 1280x720 at supersample 4).
3. Block average to the output resolution (``cv2.resize`` INTER_AREA, integer factor).
4. Exposure and uneven light: multiply by ``exposure * (1 + light_gradient * (u / (W - 1) - 0.5))``
   (brighter to the right when ``light_gradient > 0``).
5. Gaussian blur (sigma in output pixels), additive Gaussian noise (grey levels), round, clip to
   uint8.

Board colours: see board_texture.py: the square diagonally before corner 0 is black (as in
OpenCV's board images); black prints at 30, white at 220 grey levels; the background is
``background``. A board seen from behind (the camera on the +z side of the board frame, z pointing
out of the board's back) is not drawn: the frame shows only the background.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from armcal.core.errors import InputError
from armcal.core.transforms import invert_T
from armcal.drivers.sim.board_texture import BoardTexture, board_planes
from armcal.solver import BoardSpec, Intrinsics, project_points

#: A corner counts as visible when its true pixel is at least this far inside the image border.
VISIBLE_MARGIN_PX = 3.0
#: Supersampled rows processed at a time (keeps the working set in cache).
_BAND_ROWS = 128
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-5)  # px


@dataclass(frozen=True)
class RenderedView:
    """A rendered frame and the truth it was rendered from.

    Attributes:
        image: (H, W) uint8 grey image.
        corners_px: (N, 2) float64 true corner pixels in corner-id order (solver/board.py),
            distortion included, (0, 0) = centre of the top-left pixel; NaN where not visible.
        visible: (N,) bool: the corner is in front of the camera, on the printed side facing the
            camera, and at least VISIBLE_MARGIN_PX inside the image.
    """

    image: np.ndarray
    corners_px: np.ndarray
    visible: np.ndarray


def _key_of(intrinsics: Intrinsics) -> tuple:
    return (int(intrinsics.width), int(intrinsics.height),
            np.asarray(intrinsics.K, dtype=float).tobytes(),
            np.asarray(intrinsics.dist, dtype=float).tobytes())


@lru_cache(maxsize=2)
def _ray_planes(key: tuple, supersample: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates (x, y) of every supersampled pixel: two (H*ss, W*ss) float32."""
    width, height, K_bytes, dist_bytes = key
    K = np.frombuffer(K_bytes, dtype=float).reshape(3, 3)
    dist = np.frombuffer(dist_bytes, dtype=float)
    ss = supersample
    n_x, n_y = width * ss, height * ss
    cols = np.arange(n_x)
    ray_x = np.empty((n_y, n_x), np.float32)
    ray_y = np.empty((n_y, n_x), np.float32)
    for r0 in range(0, n_y, _BAND_ROWS):
        rows = np.arange(r0, min(r0 + _BAND_ROWS, n_y))
        sub_c, sub_r = (cols % ss)[None, :], (rows % ss)[:, None]
        # sheared ("n-rooks") grid: the ss*ss samples of a pixel take ss*ss distinct x offsets
        # and ss*ss distinct y offsets, each set centred on the pixel centre
        pts = np.empty((rows.size, n_x, 2), np.float32)
        pts[:, :, 0] = (cols // ss)[None, :] + (sub_c + (sub_r + 0.5) / ss) / ss - 0.5
        pts[:, :, 1] = (rows // ss)[:, None] + (sub_r + (sub_c + 0.5) / ss) / ss - 0.5
        und = cv2.undistortPoints(pts.reshape(-1, 1, 2), K, dist,
                                  criteria=_UNDISTORT_CRITERIA).reshape(rows.size, n_x, 2)
        ray_x[rows] = und[:, :, 0]
        ray_y[rows] = und[:, :, 1]
    ray_x.setflags(write=False)  # shared through the cache
    ray_y.setflags(write=False)
    return ray_x, ray_y


def _check_args(T: np.ndarray, supersample: int, blur_sigma_px: float, noise_std: float,
                exposure: float) -> None:
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"render: T_camera_board must be a finite 4x4 matrix, got shape {T.shape}")
    if not (isinstance(supersample, (int, np.integer)) and 1 <= supersample <= 16):
        raise InputError(f"render: supersample must be an integer in 1..16, got {supersample!r}")
    if blur_sigma_px < 0 or noise_std < 0 or exposure < 0:
        raise InputError(f"render: blur_sigma_px, noise_std and exposure must be >= 0, got "
                         f"{blur_sigma_px}, {noise_std}, {exposure}")


def _front_facing(board: BoardSpec, T: np.ndarray) -> np.ndarray:
    """(N,) bool per corner: the camera is on the printed side of the corner's plane."""
    planes = board_planes(board)
    per_plane = np.array([(invert_T(T @ T_bp)[:3, 3])[2] < 0.0 for T_bp, _ in planes])
    if len(planes) == 1:
        return np.full(board.n_corners, bool(per_plane[0]))
    return np.repeat(per_plane, 4)  # apriltag planes: 4 corners each, in slot order


def _true_corners(board: BoardSpec, intrinsics: Intrinsics, T: np.ndarray,
                  front_facing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts_cam = board.corner_points() @ T[:3, :3].T + T[:3, 3]
    px = project_points(pts_cam, intrinsics)
    w, h = intrinsics.width, intrinsics.height
    m = VISIBLE_MARGIN_PX
    with np.errstate(invalid="ignore"):
        inside = ((px[:, 0] >= m) & (px[:, 0] <= w - 1 - m)
                  & (px[:, 1] >= m) & (px[:, 1] <= h - 1 - m))
    visible = inside & front_facing & (pts_cam[:, 2] > 0)
    if np.any(visible):
        # Strong distortion can fold far-off points back into the image: keep a corner only when
        # undistorting its pixel gives back its own ray (what the renderer draws there).
        und = cv2.undistortPoints(px[visible].reshape(-1, 1, 2), intrinsics.K, intrinsics.dist,
                                  criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        ray = pts_cam[visible, :2] / pts_cam[visible, 2:3]
        ok = np.linalg.norm(und - ray, axis=1) < 1e-6
        visible[np.flatnonzero(visible)[~ok]] = False
    corners = np.where(visible[:, None], px, np.nan)
    return corners, visible


def _plane_map(tex: BoardTexture, T: np.ndarray) -> np.ndarray | None:
    """(3, 3) float32 map from a ray (x, y, 1) to (texel u, texel v, 1) / z for the plane at
    ``T`` (camera <- plane); None when the camera lies in the plane (seen edge-on)."""
    # ray (x, y, 1) * z = [r1 r2 t] (bx, by, 1)  =>  inv([r1 r2 t]) (x, y, 1) = (bx, by, 1) / z
    H_cam_board = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    if abs(np.linalg.det(H_cam_board)) < 1e-12:  # camera in the board plane: board seen edge-on
        return None
    A = np.linalg.inv(H_cam_board)
    tpm = tex.texels_per_metre
    M = np.array([[tpm, 0.0, tex.origin_texel[0]], [0.0, tpm, tex.origin_texel[1]],
                  [0.0, 0.0, 1.0]]) @ A  # rows 0, 1: texel coordinates times 1/z; row 2: 1/z
    return M.astype(np.float32)


def _lookup(tex: BoardTexture, M: np.ndarray, x: np.ndarray, y: np.ndarray,
            border: float) -> tuple[np.ndarray, np.ndarray]:
    """Texture values (``border`` off the paper or behind the camera) and 1/z of rays x, y."""
    limit = np.float32(30000.0)  # remap's nearest lookup saturates coordinates to int16
    inv_z = M[2, 0] * x + M[2, 1] * y + M[2, 2]
    behind = inv_z <= 1e-9
    inv_z[behind] = 1.0
    with np.errstate(over="ignore", invalid="ignore"):
        u = (M[0, 0] * x + M[0, 1] * y + M[0, 2]) / inv_z
        v = (M[1, 0] * x + M[1, 1] * y + M[1, 2]) / inv_z
    u[behind] = -10.0
    np.clip(u, -10.0, limit, out=u)
    np.clip(v, -10.0, limit, out=v)
    values = cv2.remap(tex.image, u, v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=float(border))
    return values, inv_z


def _render_supersampled(board: BoardSpec, intrinsics: Intrinsics, T: np.ndarray,
                         supersample: int, background: float) -> np.ndarray:
    """(H*ss, W*ss) float32 grey levels of the board (or background) at every sample. Several
    planes (an apriltag target's tags): the nearest plane's paper wins at every sample."""
    ray_x, ray_y = _ray_planes(_key_of(intrinsics), supersample)
    planes = []
    for T_bp, tex in board_planes(board):
        T_cp = T if len(board_planes(board)) == 1 else T @ T_bp
        if len(board_planes(board)) > 1 and invert_T(T_cp)[2, 3] >= 0.0:
            continue  # this tag is seen from behind
        M = _plane_map(tex, T_cp)
        if M is not None:
            planes.append((tex, M))
    out = np.full(ray_x.shape, background, np.float32)
    for r0 in range(0, ray_x.shape[0], _BAND_ROWS):
        x = ray_x[r0:r0 + _BAND_ROWS]
        y = ray_y[r0:r0 + _BAND_ROWS]
        if len(planes) == 1:
            out[r0:r0 + _BAND_ROWS] = _lookup(planes[0][0], planes[0][1], x, y, background)[0]
            continue
        nearest = np.zeros(x.shape, np.float32)
        for tex, M in planes:
            values, inv_z = _lookup(tex, M, x, y, -1.0)
            hit = (values >= 0.0) & (inv_z > nearest)
            out[r0:r0 + _BAND_ROWS][hit] = values[hit]
            nearest[hit] = inv_z[hit]
    return out


def render_board(board: BoardSpec, intrinsics: Intrinsics, T_camera_board: np.ndarray, *,
                 blur_sigma_px: float = 0.0, noise_std: float = 0.0, exposure: float = 1.0,
                 light_gradient: float = 0.0, background: int = 110, supersample: int = 4,
                 rng: np.random.Generator | None = None) -> RenderedView:
    """Render ``board`` seen by a camera with ``intrinsics`` from pose ``T_camera_board``.

    Args:
        board: checkerboard or ChArUco board; colours as in the module docstring.
        intrinsics: image size, K (pixels) and OpenCV distortion, applied exactly.
        T_camera_board: (4, 4) pose of the board frame in the camera frame (OpenCV: x right,
            y down, z forward), metres. The printed side faces the camera when the camera lies
            on the board's -z side.
        blur_sigma_px: Gaussian blur sigma in output pixels (0: none).
        noise_std: additive Gaussian noise, grey levels (0: none).
        exposure: overall gain on the scene radiance (1: black 30, white 220 grey levels).
        light_gradient: multiplicative left-to-right gain ramp, 1 - g/2 at the left edge to
            1 + g/2 at the right edge.
        background: grey level of the scene behind the board (before exposure).
        supersample: samples per output pixel along each axis (>= 1).
        rng: noise source; None uses a fresh ``np.random.default_rng()`` (not reproducible).

    Returns:
        RenderedView with the uint8 image and the true corner pixels / visibility.
    """
    T = np.asarray(T_camera_board, dtype=float)
    _check_args(T, supersample, blur_sigma_px, noise_std, exposure)
    w, h = intrinsics.width, intrinsics.height
    front_facing = _front_facing(board, T)
    if front_facing.any():
        hi = _render_supersampled(board, intrinsics, T, int(supersample), float(background))
        img = hi if supersample == 1 else cv2.resize(hi, (w, h), interpolation=cv2.INTER_AREA)
    else:
        img = np.full((h, w), float(background), np.float32)
    gain = np.float32(exposure) * (1.0 + np.float32(light_gradient)
                                   * (np.arange(w, dtype=np.float32) / max(w - 1, 1) - 0.5))
    img = img * gain[None, :]
    if blur_sigma_px > 0:
        ksize = 2 * int(np.ceil(4.0 * blur_sigma_px)) + 1
        img = cv2.GaussianBlur(img, (ksize, ksize), blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    if noise_std > 0:
        rng = np.random.default_rng() if rng is None else rng
        img = img + rng.normal(0.0, noise_std, img.shape).astype(np.float32)
    image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    corners, visible = _true_corners(board, intrinsics, T, front_facing)
    return RenderedView(image, corners, visible)
