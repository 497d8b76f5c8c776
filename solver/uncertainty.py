"""How accurate is the calibration? Bootstrap over frames and the Jacobian covariance.

Both measure sampling error (corner and robot pose noise) plus the arm's common-mode floor
(:mod:`armcal.solver.arm_floor`); neither sees other model bias (a flexing mount): validation does.

Per-axis numbers: translation std (mm) along the axes of the transform's parent frame (the first
subscript: base for ``T_base_camera``, tcp for ``T_tcp_board``), rotation std (deg) of the
small-angle rotation ``log(R_sample R_solution^T)`` about the same parent-frame axes.

The method's 4x4 matrix of standard deviations is reproduced correctly: the 6-vector
``[t, rotation vector]`` is sampled from a Gaussian with the estimated covariance, every sample is
turned into a 4x4 matrix, and the elementwise std is taken over all samples at the end (the
original took it inside the loop).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.core.errors import ArmcalError, DegenerateDataError
from armcal.core.frames import Setup
from armcal.core.schema import stored
from armcal.core.workers import exit_with_parent
from armcal.solver.arm_floor import floor_covariance, parent_frame_of
from armcal.solver.arm_floor import floor_of as _floor_of
from armcal.solver.bootstrap_linear import UNUSED_ROBOT_SIGMA, one_step_resamples
from armcal.solver.fit import Fit
from armcal.solver.lsq import fit, fit_trimmed, free_indices
from armcal.solver.observability import check_problem
from armcal.solver.problem import CalibrationProblem
from armcal.solver.refine import build_layout
from armcal.solver.residuals import left_jacobian, start_vector
from armcal.solver.state_index import N_TRANSFORMS_AND_SCALE, StateIndex

BOOTSTRAP_MEASURES = ("bootstrap over whole frames: sampling error from corner noise and the "
                      "arm's pose errors (frames resampled with replacement, each re-solved with "
                      "the same cost, priors and rejections)")
#: Resamples further than this many robust sds from the median on any parameter are left out of
#: the bootstrap covariance. With few frames, a resample can lose the rotation diversity of the
#: design (e.g. 5 distinct frames rotating about nearly one axis) and land tens of sds away: an
#: artefact of resampling the design, not part of the sampling error at the given design. For
#: Gaussian sampling error the cut drops < 0.1 % of the resamples.
OUTLYING_SD = 4.0
JACOBIAN_MEASURES = ("linearised covariance from the Jacobian at the solution: sampling error "
                     "from corner noise and the arm's pose errors under the noise model, the "
                     "square-size and intrinsics priors included")


@dataclass(frozen=True)
class AxisStd:
    """Per-axis standard deviations of one transform (a section of the calibration file).

    Attributes:
        translation_std_mm: (3,) along the parent frame's axes.
        rotation_std_deg: (3,) small-angle rotation about the parent frame's axes.
        axes: which axes, in words (e.g. ``"base frame"``).
        matrix_std: (4, 4) Monte-Carlo elementwise std of the 4x4 matrix (translation column in
            metres, rotation entries dimensionless).
    """

    translation_std_mm: np.ndarray = stored(decimals=4, shape=(3,))
    rotation_std_deg: np.ndarray = stored(decimals=5, shape=(3,))
    axes: str = stored()
    matrix_std: np.ndarray = stored(decimals=8, shape=(4, 4))


@dataclass(frozen=True)
class Uncertainty:
    """Uncertainty of a solution (the calibration file's ``uncertainty`` and
    ``uncertainty_jacobian``: what is not written there is ``transient``, None when read back).

    Attributes:
        transforms: transform name -> :class:`AxisStd` (keys of the section itself).
        square_size_std_mm: std of the square size (mm).
        method: ``"bootstrap"`` or ``"jacobian"``.
        measures: what the numbers measure, in words.
        n_resamples, n_failed: bootstrap resamples requested and failed (degenerate or not
            solved; None for jacobian).
        seed: the bootstrap's seed (None for jacobian).
        parameter_std: (13,) std of the 13 numbers (m, rad (rotation-vector components), m).
        covariance: (13, 13) covariance of ``[t_X, dtheta_X, t_Y, dtheta_Y, s]`` (m, rad
            small-angle about parent axes, m).
        n_outlying: resamples left out of the covariance as more than ``OUTLYING_SD`` robust
            sds from the median (see there).
        floor: the arm's common-mode floor (m, rad per axis) included, or None.
    """

    transforms: dict[str, AxisStd] = stored(inline=r"T_[A-Za-z0-9]+_[A-Za-z0-9]+")
    square_size_std_mm: float = stored(decimals=5)
    method: str = stored()
    measures: str = stored()
    n_resamples: int | None = stored(omit_none=True, default=None)
    n_failed: int | None = stored(omit_none=True, default=None)
    seed: int | None = stored(omit_none=True, default=None)
    parameter_std: np.ndarray | None = stored(transient=True, default=None, compare=False)
    covariance: np.ndarray | None = stored(transient=True, default=None, compare=False)
    n_outlying: int = stored(transient=True, default=0)
    floor: tuple[float, float] | None = stored(transient=True, default=None)


def monte_carlo_matrix_std(params6: np.ndarray, cov6: np.ndarray, n: int,
                           rng: np.random.Generator) -> np.ndarray:
    """(4, 4) elementwise std of ``T(p)`` for ``p ~ N(params6, cov6)``, ``p = [t, rotvec]``."""
    p = rng.multivariate_normal(np.asarray(params6, float), np.asarray(cov6, float), size=n,
                                method="eigh")
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = Rotation.from_rotvec(p[:, 3:]).as_matrix()
    T[:, :3, 3] = p[:, :3]
    T[:, 3, 3] = 1.0
    return T.std(axis=0, ddof=1)


def _unwrap(rv: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotation vectors (B, 3) re-expressed as the equivalent vector closest to ``ref``."""
    ang = np.linalg.norm(rv, axis=1, keepdims=True)
    alt = rv - 2 * np.pi * rv / np.maximum(ang, 1e-300)
    use = np.linalg.norm(alt - ref, axis=1) < np.linalg.norm(rv - ref, axis=1)
    return np.where(use[:, None], alt, rv)


def _core(x: np.ndarray, k: float = OUTLYING_SD) -> np.ndarray:
    """(B,) mask of the rows of ``x`` (B, n) within ``k`` robust sds (1.4826 MAD) of the median
    on every column (columns without spread, e.g. a fixed square size, are ignored)."""
    med = np.median(x, axis=0)
    mad = 1.4826 * np.median(np.abs(x - med), axis=0)
    ok = mad > 0
    if not np.any(ok):
        return np.ones(x.shape[0], bool)
    return np.all(np.abs(x - med)[:, ok] <= k * mad[ok], axis=1)


def _measures(base: str, floor: tuple[float, float] | None, cost: str,
              choice: np.ndarray | None = None) -> str:
    if choice is not None:
        base += ("; plus the spread of the choices the answer rests on (a parameter held at its "
                 "prior carries the prior's part of a free fit's error bars; an alternative "
                 "that predicts as well lies at 1.4 sigma)")
    if floor is None:
        return base + f"; the {cost} cost takes the robot poses as exact"
    if cost != "robust":
        base += ("; the fit takes the robot poses as exact (they predicted held-out frames "
                 "better than the pose-correction model), the arm's level comes from that model")
    if floor[0] == 0 and floor[1] == 0:
        return base + ("; no common-mode floor: the arm's estimated pose error is within its "
                       "repeatability")
    return (base + f"; plus the arm's common-mode floor ({floor[0] * 1e3:.3g} mm / "
            f"{np.degrees(floor[1]):.3g} deg per axis: the arm's kinematic error is smooth in "
            "the pose and shared by nearby poses, so part of it moves the calibration with it "
            "and no data from this arm can see it; taken as the larger of its preset accuracy "
            "and the level the frames show, its angle at least its position part over the work "
            "area's distance from the base (joint offsets turn what they move), and turned "
            "about the work area, so that a camera far from it inherits the arm's angular error "
            "times the distance)")


def _summarise(method, measures, setup, params13, samples13, cov_param, n_mc, rng,
               floor=None, tcp_centre=None, choice=None, **kw):
    """Build :class:`Uncertainty` from (13,) params and either (B, 13) samples (bootstrap) or
    a (13, 13) parameter covariance (jacobian); the arm's common-mode ``floor`` (m, rad per
    axis) is added to both transforms (:func:`armcal.solver.arm_floor.floor_covariance`), and
    the spread of the choices the answer rests on, ``choice`` ((13, 13) small-angle axes:
    ``Fit.choice_covariance``, :mod:`armcal.solver.prior_choice`)."""
    rotations = (StateIndex.camera_rotation, StateIndex.board_rotation)
    if samples13 is not None:
        s = samples13.copy()
        for sl in rotations:
            s[:, sl] = _unwrap(s[:, sl], params13[sl])
        pert = s - params13
        for sl in rotations:
            R0 = Rotation.from_rotvec(params13[sl])
            pert[:, sl] = (Rotation.from_rotvec(s[:, sl]) * R0.inv()).as_rotvec()
        core = _core(pert)
        kw["n_outlying"] = int(np.sum(~core))
        cov_param = np.cov(s[core], rowvar=False, ddof=1)
        cov_axes = np.cov(pert[core], rowvar=False, ddof=1)
    else:
        M = np.eye(N_TRANSFORMS_AND_SCALE)
        for sl in rotations:
            M[sl, sl] = left_jacobian(params13[sl])
        cov_axes = M @ cov_param @ M.T
    if floor is not None:
        add = floor_covariance(params13, setup, floor, tcp_centre)
        cov_axes, cov_param = cov_axes + add, cov_param + add
    if choice is not None:
        M = np.eye(N_TRANSFORMS_AND_SCALE)
        for sl in rotations:
            M[sl, sl] = left_jacobian(params13[sl])
        M_inv = np.linalg.inv(M)
        cov_axes, cov_param = cov_axes + choice, cov_param + M_inv @ choice @ M_inv.T
    out = {}
    for name, sl in zip(Setup(setup).transform_names, (StateIndex.camera, StateIndex.board),
                        strict=True):
        d = np.sqrt(np.maximum(np.diag(cov_axes)[sl], 0.0))
        mc = monte_carlo_matrix_std(params13[sl], cov_param[sl, sl], n_mc, rng)
        out[name] = AxisStd(d[:3] * 1e3, np.rad2deg(d[3:]), f"{parent_frame_of(name)} frame", mc)
    return Uncertainty(out, float(np.sqrt(max(cov_axes[12, 12], 0.0)) * 1e3), method, measures,
                       parameter_std=np.sqrt(np.maximum(np.diag(cov_param), 0.0)),
                       covariance=cov_axes, floor=floor, **kw)


def jacobian_uncertainty(result: Fit, n_monte_carlo: int = 4000,
                         seed: int = 0) -> Uncertainty:
    """Per-axis stds from ``result.covariance`` (the Jacobian at the solution)."""
    if result.covariance is None:
        raise ArmcalError(f"no covariance in the result: {result.covariance_note}")
    floor, ts = _floor_of(result), StateIndex.transforms_and_scale
    return _summarise("jacobian", _measures(JACOBIAN_MEASURES, floor, result.cost,
                                                 result.choice_covariance), result.setup,
                      result.parameters[ts], None, result.covariance[ts, ts], n_monte_carlo,
                      np.random.default_rng(seed), floor=floor,
                      tcp_centre=result.tcp_centre_m, choice=result.choice_covariance,
                      seed=seed)


# --- bootstrap ----------------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(problem: CalibrationProblem, result: Fit,
                 parent_pid: int | None = None) -> None:
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    _WORKER["problem"], _WORKER["result"] = problem, result


def resolve_resample(problem: CalibrationProblem, result: Fit,
                     sample: np.ndarray) -> np.ndarray | None:
    """Re-solve on the used frames picked by ``sample`` (indices into ``result.used_frames``,
    repeats allowed) the way the main solve did: the same cost (robust with pose corrections at
    the estimated robot sigmas, trimmed, or plain), the same priors and intrinsics freedom, the
    main solve's rejections (frames and corners), starting from the solution. Returns the (13,)
    parameters, or None when the resample cannot determine them."""
    opt = result.options
    frames = [result.frame_indices[k] for k in sample]
    try:
        check_problem(problem, frames=sorted(set(frames)))
    except DegenerateDataError:
        return None
    masks = {result.frame_indices[k]: result.point_masks[k] for k in set(sample.tolist())}
    robust = opt.cost == "robust"
    he = result.hand_eye
    L = build_layout(problem, frames, masks, opt, result.corner_sigma_weight_px,
                     result.robot_sigma or UNUSED_ROBOT_SIGMA, he.intrinsics, robust,
                     result.priors, result.intrinsics_refined)
    theta0 = start_vector(L, he.T_mount_camera, he.T_mount_board, he.square_size,
                          result.corrections_theta[np.asarray(sample)] if robust else None)
    free = free_indices(L, opt.fix_square_size, not opt.refine_k3)
    if opt.cost == "trimmed":
        f, _, _ = fit_trimmed(L, theta0, free, opt.trim_fraction, max_nfev=opt.max_nfev)
    else:
        f = fit(L, theta0, free, opt.loss if robust else None, opt.loss_scale, opt.max_nfev,
                jacobian=False, tol=1e-8)   # changes the answer by ~1e-7 mm, 1e-6 of its std
    ix = StateIndex
    if not np.all(np.isfinite(f.theta[ix.transforms_and_scale])):
        return None
    out = f.theta[ix.transforms_and_scale].copy()
    out[ix.scale] *= L.s0
    return out


def _run_chunk(samples: list) -> list:
    p, r = _WORKER["problem"], _WORKER["result"]
    return [resolve_resample(p, r, s) for s in samples]


#: ``bootstrap``'s ways of solving a resample.
BOOTSTRAP_METHODS = ("auto", "one-step", "re-solve")


def bootstrap(problem: CalibrationProblem, result: Fit, n_resamples: int = 100,
              seed: int = 0, workers: int = 2, n_monte_carlo: int = 4000,
              progress=None, method: str = "auto") -> Uncertainty:
    """Bootstrap over whole frames: ``n_resamples`` resamples of the used frames with
    replacement (drawn up front from ``np.random.default_rng(seed)``), each solved by one
    Gauss-Newton step from the solution (``method`` "one-step"; "auto" for the robust and
    plain costs, :mod:`armcal.solver.bootstrap_linear`) or refined from it by a full re-solve
    on ``workers`` processes (1 runs in this process; "re-solve", and "auto" for the trimmed
    cost, whose trimming a step cannot follow). The answer depends only on the seed, not on the
    number of workers. ``progress(done, total)``, when given, is called as resamples finish.
    Raises ArmcalError when fewer than half the resamples can be solved (a tiny session)."""
    if method not in BOOTSTRAP_METHODS:
        raise ValueError(f"bootstrap method {method!r}: expected one of {BOOTSTRAP_METHODS}")
    rng = np.random.default_rng(seed)
    F = len(result.frame_indices)
    samples = [rng.integers(0, F, size=F) for _ in range(n_resamples)]
    workers = max(1, int(workers))
    one_step = method == "one-step" or (method == "auto" and result.cost != "trimmed")
    report = progress or (lambda done, total: None)
    if one_step:
        outs = list(one_step_resamples(problem, result, samples))
    elif workers == 1:
        _init_worker(problem, result)
        try:
            outs = []
            for sample in samples:
                outs.append(resolve_resample(problem, result, sample))
                report(len(outs), n_resamples)
        finally:
            _WORKER.clear()
    else:
        n_chunks = min(n_resamples, workers * 4)
        chunks = [samples[i::n_chunks] for i in range(n_chunks)]
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        outs, done = [None] * n_resamples, 0
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(problem, result, os.getpid())) as pool:
            futures = {pool.submit(_run_chunk, chunk): i for i, chunk in enumerate(chunks)}
            for future in as_completed(futures):
                i = futures[future]
                for j, o in enumerate(future.result()):
                    outs[i + j * n_chunks] = o
                done += len(chunks[i])
                report(done, n_resamples)
    good = np.array([o for o in outs if o is not None and np.all(np.isfinite(o))])
    if good.shape[0] < max(2, n_resamples / 2):
        # error bars from the solvable minority of resamples would be biased low
        raise ArmcalError(f"bootstrap failed: only {good.shape[0]} of {n_resamples} resamples "
                          "could be solved (at least half are needed)")
    params = np.concatenate([result.parameters[StateIndex.transforms],
                             [result.hand_eye.square_size]])
    floor = _floor_of(result)
    base = BOOTSTRAP_MEASURES if not one_step else BOOTSTRAP_MEASURES.replace(
        "each re-solved", "each solved by one Gauss-Newton step from the solution")
    return _summarise("bootstrap", _measures(base, floor, result.cost, result.choice_covariance),
                      result.setup, params, good, None, n_monte_carlo, rng, floor=floor,
                      tcp_centre=result.tcp_centre_m, choice=result.choice_covariance,
                      n_resamples=n_resamples,
                      n_failed=n_resamples - good.shape[0], seed=seed)
