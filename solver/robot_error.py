"""How wrong are the arm's reported poses? Variance components of the per-frame pose corrections.

Each reported tool pose carries a correction ``delta = (rho m, phi rad)`` with a Gaussian prior of
per-axis sigma ``(sigma_t, sigma_t, sigma_t, sigma_r, sigma_r, sigma_r)`` (docs/method.md,
"Robot error"). Given a fit, the redundancy of each prior row is ``r = 1 - C_kk`` with ``C`` the
posterior covariance of ``delta'`` (``delta`` in prior-sigma units); the variance-component
estimate of a sigma is ``sigma^2 * sum(delta'^2) / sum(r)`` over its rows (Helmert / Foerstner).
Before outlier rejection the robust form is used: the median over frames of each frame's ratio,
so that a frame 20 mm off cannot set the level for the others.

The per-frame blocks of ``C`` come from the problem's structure (bundle-adjustment Schur
complement), never from a dense Jacobian: memory grows linearly with the frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.solver.robot_sigma import RobotSigma

#: Median of chi-square(3) / 3: the robust estimate's consistency factor for three components.
_MEDIAN_CHI2_3 = 0.7887
#: Pseudo-observations of the preset (log-space blend): weighs in only when the data say little.
PRESET_WEIGHT = 0.5
#: Sigmas are kept within this factor of the preset either way (a guard against a degenerate
#: design, reported when hit, never silent).
SANITY_FACTOR = 1.0e3


@dataclass(frozen=True)
class RobotSigmaEstimate:
    """Estimated per-axis robot pose sigmas and how well the data determined them.

    Attributes:
        sigma: the estimate (blended with the preset by redundancy).
        redundancy_translation, redundancy_rotation: sum of the redundancy numbers behind each
            (about 3 per frame when the data fully determine the corrections).
        robust: the median form (before outlier rejection) was used.
        limited: the estimate hit the sanity range (SANITY_FACTOR around the preset).
    """

    sigma: RobotSigma
    redundancy_translation: float
    redundancy_rotation: float
    robust: bool
    limited: bool


def delta_covariance_diagonal(H: np.ndarray, B: np.ndarray, S: np.ndarray) -> np.ndarray:
    """(F, 6) diagonal of the posterior covariance of every frame's ``delta'``.

    Args:
        H: (F, 6, 6) per-frame normal matrices of ``delta'`` (corner rows + prior identity).
        B: (F, 6, n) coupling blocks ``D_delta^T W D_global`` of each frame.
        S: (n, n) Schur complement of the global parameters (their information with the
            corrections eliminated, priors included).
    """
    Hinv = np.linalg.inv(H)
    M = Hinv @ B                                         # (F, 6, n)
    Sinv = np.linalg.pinv(S)
    extra = np.einsum("fkn,nm,fkm->fk", M, Sinv, M)
    return np.einsum("fkk->fk", Hinv) + extra


def estimate_robot_sigma(delta_prime: np.ndarray, cov_diag: np.ndarray, current: RobotSigma,
                         preset: RobotSigma, *, robust: bool) -> RobotSigmaEstimate:
    """Variance-component estimate of the robot pose sigmas.

    Args:
        delta_prime: (F, 6) corrections in units of the ``current`` sigmas.
        cov_diag: (F, 6) :func:`delta_covariance_diagonal` at the fit.
        preset: the arm preset's sigmas, blended in by redundancy.
        robust: median over frames (before rejection) instead of the pooled sum.
    """
    d2 = np.asarray(delta_prime, float) ** 2
    red = np.clip(1.0 - np.asarray(cov_diag, float), 1e-6, 1.0)
    out, reds, limited = [], [], False
    for sl, sigma, axis_preset in ((slice(0, 3), current.translation_m, preset.translation_m),
                                   (slice(3, 6), current.rotation_rad, preset.rotation_rad)):
        ssq, r = d2[:, sl].sum(axis=1), red[:, sl].sum(axis=1)
        if robust:
            ratio = float(np.median(ssq / r)) / _MEDIAN_CHI2_3
        else:
            ratio = float(ssq.sum() / r.sum())
        est = sigma * np.sqrt(max(ratio, 1e-12))
        R = float(r.sum())
        blended = float(np.exp((PRESET_WEIGHT * np.log(axis_preset) + R * np.log(est))
                               / (PRESET_WEIGHT + R)))
        lo, hi = axis_preset / SANITY_FACTOR, axis_preset * SANITY_FACTOR
        limited |= not lo <= blended <= hi
        out.append(float(np.clip(blended, lo, hi)))
        reds.append(R)
    return RobotSigmaEstimate(RobotSigma(out[0], out[1]), reds[0], reds[1], robust, limited)
