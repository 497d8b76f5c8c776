"""What a user must be told about a fit, one line each (``Analysis.findings``).

- the arm's pose error is far above its preset (its absolute accuracy is worse than assumed), or,
  with the level held, the pose corrections reach several prior sigmas;
- the square size is pulled beyond its tolerance (with the camera shift that causes), or the
  scale is strongly correlated with the camera's position (the poses do not pin the scale);
- the given intrinsics disagree with the frames (the refined ones moved by more than twice the
  prior's sigma).
"""

from __future__ import annotations

import numpy as np

from armcal.solver.state_index import StateIndex

#: The arm's estimated level counts as "far above the preset" beyond this factor.
ROBOT_FACTOR = 3.0
#: |correlation| of the square size with a camera translation axis counted as strong.
STRONG_CORRELATION = 0.9
#: Intrinsics moved by more than this many prior sigmas are reported as a disagreement.
INTRINSICS_Z = 2.0


def _robot(result) -> list[str]:
    if result.robot_sigma is None or result.robot_sigma_preset is None:
        return []
    pt, pr = result.robot_sigma_preset.translation_m, result.robot_sigma_preset.rotation_rad
    et, er = result.robot_sigma.translation_m, result.robot_sigma.rotation_rad
    model = result.options.robot_model
    out = []
    if result.robot_sigma_estimated:
        ratio = max(et / pt, er / pr)
        if ratio > ROBOT_FACTOR:
            out.append(f"the arm's reported poses are off by about {et * 1e3:.2f} mm / "
                       f"{np.degrees(er):.3f} deg per axis (estimated from the frames), "
                       f"{ratio:.0f} times the '{model}' preset ({pt * 1e3:g} mm / "
                       f"{np.degrees(pr):g} deg): the arm is less accurate than assumed; the "
                       "error bars include the estimated level")
        if result.robot_sigma_limited:
            out.append("the arm's error level hit the estimate's sanity range (1000x the "
                       "preset either way): too few frames, or poses that do not determine it")
        return out
    d = np.asarray(result.corrections_theta, float)
    if d.size:
        z = np.abs(d) / result.robot_sigma.per_axis()
        if z.max() > ROBOT_FACTOR:
            mm = np.linalg.norm(d[:, :3], axis=1).max() * 1e3
            deg = np.degrees(np.linalg.norm(d[:, 3:], axis=1).max())
            out.append(f"robot pose corrections reach {z.max():.0f} prior sigmas (up to "
                       f"{mm:.2f} mm / {deg:.3f} deg): the arm is less accurate than the prior "
                       "assumes; let the solve estimate its level, or choose another robot "
                       "model")
    return out


def _square(result) -> list[str]:
    priors, C = result.priors, result.covariance
    if result.square_size_fixed or priors is None or priors.square_size_sigma_m is None:
        return []
    s, s0 = result.hand_eye.square_size, priors.square_size_m
    tol = priors.square_size_sigma_m / s0
    out = []
    shift = None
    t, sc = StateIndex.camera_translation, StateIndex.scale
    if C is not None and C[sc, sc] > 0:
        shift = C[t, sc] / C[sc, sc] * (s - s0) * 1e3
        corr = C[t, sc] / np.sqrt(np.maximum(np.diag(C)[t] * C[sc, sc], 1e-300))
        k = int(np.argmax(np.abs(corr)))
        if abs(corr[k]) > STRONG_CORRELATION:
            out.append(f"the square size and the camera's {'xyz'[k]} position are strongly "
                       f"correlated ({corr[k]:+.3f}): these poses do not pin the scale, so the "
                       f"board's tolerance ({tol:.2%}) decides it; larger translations between "
                       "poses (or a measured square size) would")
    if abs(s / s0 - 1) > tol:
        moved = "" if shift is None else \
            f"; against the nominal size that moves the camera by {np.linalg.norm(shift):.1f} mm"
        out.insert(0, f"the frames pull the square size to {s * 1e3:.4f} mm, "
                      f"{(s / s0 - 1):+.2%} from the nominal {s0 * 1e3:.4f} mm (beyond its "
                      f"{tol:.2%} tolerance){moved}: measure the board and set square_size "
                      "(or square_size_tolerance) in the board file")
    return out


def _intrinsics(result) -> list[str]:
    priors = result.priors
    if not result.intrinsics_refined or priors is None or priors.intrinsics is None:
        return []
    given, now = priors.intrinsics, result.hand_eye.intrinsics
    sig = np.asarray(priors.intrinsics_sigma, float)
    values_given = np.array([given.K[0, 0], given.K[1, 1], given.K[0, 2], given.K[1, 2]])
    values_now = np.array([now.K[0, 0], now.K[1, 1], now.K[0, 2], now.K[1, 2]])
    z = (values_now - values_given) / sig[:4]
    if np.max(np.abs(z)) <= INTRINSICS_Z:
        return []
    parts = [f"fx {values_now[0] / values_given[0] - 1:+.2%}",
             f"fy {values_now[1] / values_given[1] - 1:+.2%}",
             f"cx {values_now[2] - values_given[2]:+.1f} px",
             f"cy {values_now[3] - values_given[3]:+.1f} px"]
    return [f"the given intrinsics disagree with these frames: refined {', '.join(parts)} "
            f"(up to {np.max(np.abs(z)):.1f} prior sigmas); the solve uses the refined ones "
            "(--fix-intrinsics holds the given ones)"]


def findings(fit) -> tuple[str, ...]:
    """Every finding about ``fit`` (a :class:`~armcal.solver.fit.Fit`), one line each."""
    return tuple(_robot(fit) + _square(fit) + _intrinsics(fit))
