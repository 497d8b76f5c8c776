"""Is the answer determined by the data? Checks before solving and at the solution.

Before solving (:func:`check_problem`, robot poses only): at least 3 usable frames; the tool must
rotate by at least ``min_rotation_deg`` between some pair of frames; the relative rotations must
not all share one axis (hand-eye calibration with rotations about a single axis leaves the
translation along that axis undetermined). Raises :class:`DegenerateDataError` naming what cannot
be determined.

At the solution (:func:`information_report`): the information matrix of the global parameters
(corrections marginalised) gives a condition number of its correlation form and, per parameter,
the variance inflation ``sqrt(C_kk I_kk)`` (how much correlation with the other parameters
widens its uncertainty); parameters with a large inflation are reported as weakly determined.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armcal.core.errors import DegenerateDataError
from armcal.core.rotations import rotvec_from_matrix
from armcal.core.schema import stored
from armcal.solver.problem import CalibrationProblem

MIN_CORNERS = 6


@dataclass(frozen=True)
class ObservabilityReport:
    """What the data determine.

    Attributes:
        n_frames: usable frames (at least ``MIN_CORNERS`` corners).
        max_rotation_deg: largest relative tool rotation between two frames.
        axis_spread_deg: how far the relative rotation axes spread from their common direction
            (largest deviation, degrees; 0 = all about one axis).
        condition_number: of the correlation form of the information matrix (None before
            solving).
        inflation: parameter name -> variance inflation factor (>= 1; None before solving).
        weak_parameters: names of weakly determined parameters.
        notes: one-line findings.
    """

    n_frames: int = stored()
    max_rotation_deg: float = stored(decimals=3)
    axis_spread_deg: float = stored(decimals=3)
    condition_number: float | None = stored(significant=4, default=None)
    inflation: dict | None = stored(transient=True, default=None)
    weak_parameters: tuple[str, ...] = stored(default=())
    notes: tuple[str, ...] = stored(default=())


def relative_rotations(T_base_tcp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles (rad) and unit axes (tcp frame of the first frame of each pair) of
    ``R_i^T R_j`` for every pair i < j of (F, 4, 4) tool poses: (M,), (M, 3)."""
    R = np.asarray(T_base_tcp, float)[:, :3, :3]
    i, j = np.triu_indices(R.shape[0], k=1)
    # numpy's conversion: 3x scipy's speed on the 80 000 pairs of 400 frames
    rv = rotvec_from_matrix(np.einsum("pba,pbc->pac", R[i], R[j])).reshape(-1, 3)
    ang = np.linalg.norm(rv, axis=1)
    return ang, rv / np.maximum(ang, 1e-300)[:, None]


def rotation_spread(ang: np.ndarray, axes: np.ndarray, min_rotation_deg: float = 5.0
                    ) -> tuple[float, float, np.ndarray]:
    """(largest relative rotation (deg), spread of the rotation axes (deg), their common
    axis (3,)) of pairwise relative rotations ``ang`` (M,) rad and unit ``axes`` (M, 3); the
    spread is over the pairs rotating by at least min(2, min_rotation_deg / 2) deg."""
    max_deg = float(np.rad2deg(ang.max()))
    a = axes[ang >= np.deg2rad(min(2.0, 0.5 * min_rotation_deg))]
    if a.shape[0] == 0:
        return max_deg, 0.0, np.array([0.0, 0.0, 1.0])
    _, v = np.linalg.eigh(a.T @ a)
    u = v[:, -1]
    dev = np.rad2deg(np.arccos(np.clip(np.abs(a @ u), 0.0, 1.0)))
    return max_deg, float(dev.max()), u


@lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, k=1)``, read-only and kept (the bootstrap asks for the same few
    sizes a hundred times; each call costs ~30 us)."""
    out = np.triu_indices(n, k=1)
    for a in out:
        a.flags.writeable = False
    return out


def degenerate_subsets(problem: CalibrationProblem, frame_sets, min_frames: int = 3,
                       min_rotation_deg: float = 5.0, parallel_tol_deg: float = 3.0
                       ) -> np.ndarray:
    """(B,) True for the frame sets (observation indices) that :func:`check_problem` refuses:
    the same tests, from the pairwise rotations of all frames computed once (the bootstrap's
    many resamples: 0.03 ms each instead of 0.3)."""
    obs = problem.observations
    need = min(MIN_CORNERS, problem.board.n_corners)
    usable = sorted({int(i) for s in frame_sets for i in s if obs[int(i)].corner_ids.size >= need})
    at = {f: k for k, f in enumerate(usable)}
    bad = np.ones(len(frame_sets), bool)
    if len(usable) < 2:
        return bad
    ang, axes = relative_rotations(np.array([obs[i].T_base_tcp for i in usable]))
    n = len(usable)
    pair = np.full((n, n), -1)
    pair[np.triu_indices(n, k=1)] = np.arange(ang.size)
    for b, frames in enumerate(frame_sets):
        k = np.array(sorted({at[int(i)] for i in frames if int(i) in at}), int)
        if k.size < min_frames:
            continue
        sel = pair[np.ix_(k, k)][_upper_pairs(k.size)]
        max_deg, spread, _ = rotation_spread(ang[sel], axes[sel], min_rotation_deg)
        bad[b] = max_deg < min_rotation_deg or spread < parallel_tol_deg
    return bad


def check_problem(problem: CalibrationProblem, min_frames: int = 3,
                  min_rotation_deg: float = 5.0, parallel_tol_deg: float = 3.0,
                  frames=None) -> ObservabilityReport:
    """Pre-solve checks on the frames ``frames`` (default: all with enough corners)."""
    obs = problem.observations
    need = min(MIN_CORNERS, problem.board.n_corners)  # a single tag has 4
    idx = [i for i in (range(len(obs)) if frames is None else frames)
           if obs[i].corner_ids.size >= need]
    if len(idx) < min_frames:
        n_seen = sum(o.corner_ids.size >= need for o in obs)
        which = (f"only {len(idx)} usable frames (with >= {need} corners)" if frames is None
                 or n_seen == len(idx) else
                 f"only {len(idx)} frames left to solve on ({n_seen} with >= {need} corners, "
                 "the others rejected as outliers or left out)")
        raise DegenerateDataError(
            f"{which}; at least {min_frames} with rotations about two axes are needed to "
            "determine the transforms")
    T = np.array([obs[i].T_base_tcp for i in idx])
    ang, axes = relative_rotations(T)
    max_deg, spread, u = rotation_spread(ang, axes, min_rotation_deg)
    x_name = "T_base_camera" if problem.setup == "eye-to-hand" else "T_tcp_camera"
    y_name = "T_tcp_board" if problem.setup == "eye-to-hand" else "T_base_board"
    if max_deg < min_rotation_deg:
        raise DegenerateDataError(
            f"the tool rotates by at most {max_deg:.2f} deg between frames (< {min_rotation_deg:g}"
            f" deg): {x_name} and {y_name} cannot be separated (their translations and rotation "
            "are undetermined); add poses with larger tilts about two axes")
    if spread < parallel_tol_deg:
        u = np.round(u * np.sign(u[np.argmax(np.abs(u))]), 2) + 0.0   # no '-0.00'
        raise DegenerateDataError(
            f"all relative rotations are about one axis (tcp-frame axis [{u[0]:.2f}, "
            f"{u[1]:.2f}, {u[2]:.2f}], within {spread:.1f} deg): the translation along that axis "
            f"cannot be determined ({y_name} along it, {x_name} along its image); add poses "
            "that rotate about a second axis")
    notes = []
    if spread < 10.0:
        notes.append(f"relative rotation axes spread only {spread:.1f} deg; translations along "
                     "the common axis are weakly determined")
    return ObservabilityReport(len(idx), max_deg, spread, notes=tuple(notes))


def information_report(info: np.ndarray, names, base: ObservabilityReport | None = None,
                       weak_inflation: float = 200.0, singular_cond: float = 1e13
                       ) -> ObservabilityReport:
    """Condition and weakly determined parameters from an (n, n) information matrix.

    Raises :class:`DegenerateDataError` when the matrix is numerically singular, naming the
    parameters in its null direction."""
    info = np.asarray(info, float)
    d = np.sqrt(np.maximum(np.diag(info), 1e-300))
    corr = info / np.outer(d, d)
    ev, evec = np.linalg.eigh(corr)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")
    if not np.isfinite(cond) or cond > singular_cond:
        null = evec[:, 0]
        bad = [n for n, c in zip(names, null, strict=True) if abs(c) > 0.3 * np.abs(null).max()]
        raise DegenerateDataError(f"the data do not determine {', '.join(bad)} (information "
                                  f"matrix singular, condition {cond:.2g})")
    C = np.linalg.inv(corr)
    infl = np.sqrt(np.maximum(np.diag(C), 1.0))
    inflation = {n: float(f) for n, f in zip(names, infl, strict=True)}
    weak = tuple(n for n, f in inflation.items() if f > weak_inflation)
    notes = list(base.notes) if base else []
    if weak:
        notes.append(f"weakly determined (variance inflation > {weak_inflation:g}): "
                     + ", ".join(weak))
    b = base or ObservabilityReport(0, float("nan"), float("nan"))
    return ObservabilityReport(b.n_frames, b.max_rotation_deg, b.axis_spread_deg, cond,
                               inflation, weak, tuple(notes))
