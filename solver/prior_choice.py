"""What the frames cannot fix stays at its prior (docs/method.md, "Priors the frames cannot
overrule").

The default solve frees the square size (under its tolerance prior) and refines the intrinsics
(under the factory prior when given). On real cells the frames often cannot tell these apart
from the camera's depth (few or narrow poses), and a frame's corners share its pose error, so the
fit looks more certain than it is and pulls them far from their priors. :func:`hold_or_refine`
keeps each group (the square size; the intrinsics) at its prior unless the frames determine it:

- **determined**: its posterior standard deviation in the free fit is well inside the prior's
  (:data:`DETERMINED_RATIO`; estimated intrinsics have no prior and pass);
- **not pulled**: the free value lies within :data:`PULL_SIGMAS` prior sigmas of the prior's
  (a larger pull is never used silently: the group is held, the free answer reported with the
  camera shift between the two, and the verdict says "needs attention");
- **moved**: the frames move it from the prior's value beyond their own noise: the move's
  squared Mahalanobis length under the free fit's posterior covariance of the group exceeds the
  99 % point of chi-square with as many degrees of freedom as judged parameters
  (:data:`MOVED_CHI2_99`; an exact prior is not traded for the fit's noise, and judging the
  largest of four moves alone against 2 sds would refine one exact group in six);
- **not refuted by held-out frames**: freeing it does not raise the held-out RMS of
  cross-validation (same folds, paired over the frames both fits kept) by more than
  :data:`GAIN_SIGMAS` standard errors of the paired difference. A positive held-out gain is not
  required: where the arm's error dominates prediction, a real focal or scale error is invisible
  to it (measured on the realistic cells: requiring a gain held factory intrinsics that were
  1.5 % off and tripled the median camera error), while the posterior sees it.

The error bars of the answer contain the choice: for a held group the part of the free fit's
covariance that the group carries (so the bars are a free fit's, centred on the held answer),
and for an alternative that predicts as well within noise half the outer product of the camera
and board shift to it (it lies at 1.4 sigma). Both are ``Fit.choice_covariance`` (13, 13), in
the small-angle axes of :mod:`armcal.solver.uncertainty`, added by the error bars.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from armcal.core.errors import ArmcalError
from armcal.core.rotations import rotvec_from_matrix
from armcal.core.schema import stored
from armcal.core.transforms import T_from_rotvec, rotation_angle_between
from armcal.solver.fit import Fit
from armcal.solver.handeye import HandEye
from armcal.solver.problem import CalibrationProblem
from armcal.solver.state_index import N_TRANSFORMS_AND_SCALE, StateIndex

#: A group is determined by the frames when its posterior sd is below this share of its prior's
#: (the frames then carry at least three times the prior's information).
DETERMINED_RATIO = 0.5
#: A free value this many prior sigmas from the prior's is a pull, never used silently.
PULL_SIGMAS = 3.0
#: 99 % points of chi-square by degrees of freedom: a group's move from the prior's value,
#: squared in its posterior's metric, must exceed this to count as a move.
MOVED_CHI2_99 = {1: 6.635, 2: 9.210, 3: 11.345, 4: 13.277}
#: Freeing a group must not raise the held-out RMS by more than this many standard errors.
GAIN_SIGMAS = 2.0
#: The alternative at 1.4 sigma: weight of its shift's outer product in the error bars.
ALTERNATIVE_WEIGHT = 0.5
#: The intrinsics judged for determination and pull: fx, fy, cx, cy.
N_JUDGED_INTRINSICS = 4


@dataclass(frozen=True)
class PriorDecision:
    """What was decided for one group of parameters, and on what evidence (the calibration
    file's ``prior_decisions``).

    Attributes:
        quantity: ``"square size"`` or ``"intrinsics"``.
        decision: ``"refined"`` (free under its prior) or ``"held"`` (at the prior's value).
        reason: one line.
        pull_sigmas: largest |free - prior| / prior sigma (None: no prior).
        posterior_over_prior: largest posterior sd / prior sd in the free fit (None: no prior).
        held_out_gain_px: held-out RMS with the group held minus with it free (px; > 0: free
            predicts better), and its standard error; None when not compared.
        camera_shift_mm, camera_shift_deg: the camera between this answer and the one with
            the group decided the other way (held for a refined group, refined for a held one);
            camera_shift_sigma: the same on the worst axis, in the answer's 1-sigma (the
            Jacobian's, choice spread included).
    """

    quantity: Literal["square size", "intrinsics"] = stored()
    decision: Literal["held", "refined"] = stored()
    reason: str = stored()
    pull_sigmas: float | None = stored(decimals=3, default=None)
    posterior_over_prior: float | None = stored(decimals=3, default=None)
    held_out_gain_px: float | None = stored(decimals=4, default=None)
    held_out_gain_noise_px: float | None = stored(decimals=4, default=None)
    camera_shift_mm: float = stored(decimals=3, default=0.0)
    camera_shift_deg: float = stored(decimals=4, default=0.0)
    camera_shift_sigma: float | None = stored(decimals=3, default=None)

    @property
    def pulled(self) -> bool:
        return self.pull_sigmas is not None and self.pull_sigmas > PULL_SIGMAS


@dataclass(frozen=True)
class PriorChoice:
    """The fit with each group held or refined (``fit``; its ``choice_covariance`` holds the
    choice's spread), the decisions, the free fit when it was not kept, and, when more than one
    group was refined, the camera's shift to the answer with every group held at its prior
    (``priors_held_shift``: mm, sigma on the worst axis; None otherwise)."""

    fit: Fit
    decisions: tuple[PriorDecision, ...]
    free_fit: Fit
    priors_held_shift: tuple[float, float] | None = None


@dataclass(frozen=True)
class _Group:
    """A group of parameters with a prior: where it sits in the free fit's parameters
    (``judged``: the ones its pull and determination are judged on; ``carried``: all of them,
    for the covariance the group carries), the prior, and the options that hold it."""

    name: str
    judged: np.ndarray
    carried: np.ndarray
    prior_mean: np.ndarray | None
    prior_sd: np.ndarray | None
    hold: dict


def _groups(fit: Fit) -> list[_Group]:
    ix = StateIndex(len(fit.parameters) - N_TRANSFORMS_AND_SCALE)
    priors, out = fit.priors, []
    if not fit.square_size_fixed and priors is not None \
            and priors.square_size_sigma_m is not None:
        scale = np.array([ix.scale])
        out.append(_Group("square size", scale, scale, np.array([priors.square_size_m]),
                          np.array([priors.square_size_sigma_m]), {"fix_square_size": True}))
    if fit.intrinsics_refined:
        mean = sd = None
        start = priors.intrinsics if priors is not None and priors.intrinsics is not None \
            else fit.intrinsics_given
        if start is not None:  # the given intrinsics, or the session's own estimate
            K = start.K
            mean = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        if priors is not None and priors.intrinsics is not None:
            sd = np.asarray(priors.intrinsics_sigma, float)[:N_JUDGED_INTRINSICS]
        start = ix.intrinsics.start
        out.append(_Group("intrinsics", np.arange(start, start + N_JUDGED_INTRINSICS),
                          np.arange(start, ix.n_global), mean, sd,
                          {"refine_intrinsics": False, "intrinsics_prior": None}))
    return out


def hold_or_refine(problem: CalibrationProblem, free: Fit, folds: int, seed: int = 0
                   ) -> PriorChoice:
    """Hold each group the frames cannot fix at its prior (module docstring); ``free`` is the
    solve with every group free under its prior. Cross-validation uses ``folds`` folds (fewer
    than 2: no held-out comparison, so nothing is freed that has a prior to hold)."""
    from armcal.solver.refine import solve

    groups = _groups(free)
    if not groups:
        return PriorChoice(free, (), free)
    judged = [_judge(free, g) for g in groups]
    held = {g.name for g, (pull, ratio, moved) in zip(groups, judged, strict=True)
            if (pull is not None and pull > PULL_SIGMAS)
            or (ratio is not None and ratio >= DETERMINED_RATIO)
            or (moved is not None and moved <= 1.0)}
    candidates = [g for g in groups if g.name not in held]
    options = free.options
    for g in groups:
        if g.name in held:
            options = dataclasses.replace(options, **g.hold)
    base = free if not held else solve(problem, options, guess=free.initial_guess)
    gains, alternatives = {}, {}
    for g in candidates:  # held where held-out frames refute freeing it
        held_opt = dataclasses.replace(options, **g.hold)
        # the answer with the group held, to first order: the free posterior conditioned on
        # the prior's value (a solve of its own costs a robust solve; cross-validation steps
        # from it by one Gauss-Newton step per fold anyway)
        other = _conditioned(base, g, held_opt)
        try:
            gains[g.name] = _held_out_gain(problem, other, base, folds, seed)
        except ArmcalError:
            gains[g.name] = None
        gain = gains[g.name]  # not measurable (too few frames): the frames' word stands
        if gain is not None and gain[0] < -GAIN_SIGMAS * gain[1]:
            try:
                base = solve(problem, held_opt, guess=free.initial_guess)
            except ArmcalError:  # cannot be held (too few frames for the rest): stays free
                continue
            held.add(g.name)
            options = held_opt
        else:
            alternatives[g.name] = other
    decisions = tuple(_decision(g, j, gains.get(g.name), g.name in held, free, base)
                      for g, j in zip(groups, judged, strict=True))
    spread = _choice_covariance(free, base, groups, held, decisions)
    base = dataclasses.replace(base, choice_covariance=spread)
    decisions = tuple(_with_shift(d, base, free if d.decision == "held"
                                  else alternatives.get(d.quantity)) for d in decisions)
    refined = [g for g in groups if g.name not in held]
    combined = _joint_shift(free, base, refined) if len(refined) > 1 else None
    return PriorChoice(base, decisions, free, combined)


def _conditioned(fit: Fit, g: _Group, held_options) -> Fit:
    """``fit`` with group ``g`` held at its prior's value and the transforms (and square size)
    moved by the conditional mean of its posterior: ``-C_xg C_gg^-1 (g_fit - g_prior)``, the
    held answer to first order (exact for a linear model). For cross-validation and shifts; the
    answer itself, when a group is held, is solved."""
    C = fit.covariance
    n13 = N_TRANSFORMS_AND_SCALE
    values = fit.parameters.copy()
    given = fit.priors.intrinsics if fit.priors is not None and fit.priors.intrinsics is not None \
        else fit.intrinsics_given
    if g.name == "intrinsics":
        target = np.concatenate([[given.K[0, 0], given.K[1, 1], given.K[0, 2], given.K[1, 2]],
                                 given.dist])[:g.carried.size]
    else:
        target = g.prior_mean
    if C is not None:
        shift = -C[np.ix_(np.arange(n13), g.carried)] @ np.linalg.pinv(
            C[np.ix_(g.carried, g.carried)]) @ (values[g.carried] - target)
        values[:n13] += shift
    values[g.carried] = target
    X = T_from_rotvec(values[StateIndex.camera_rotation], values[StateIndex.camera_translation])
    Y = T_from_rotvec(values[StateIndex.board_rotation], values[StateIndex.board_translation])
    he = fit.hand_eye
    square = float(values[StateIndex.scale])
    intrinsics = given if g.name == "intrinsics" else he.intrinsics
    return dataclasses.replace(
        fit, hand_eye=HandEye(he.setup, X, Y, square, intrinsics), options=held_options,
        parameters=values[:n13] if g.name == "intrinsics" else values,
        parameter_names=fit.parameter_names[:n13] if g.name == "intrinsics"
        else fit.parameter_names,
        covariance=None, square_size_fixed=fit.square_size_fixed or g.name == "square size",
        intrinsics_refined=fit.intrinsics_refined and g.name != "intrinsics",
        choice_covariance=None)


def _joint_shift(free: Fit, answer: Fit, groups: list[_Group]) -> tuple[float, float] | None:
    """(mm, sigma on the worst axis) the camera would move with every group of ``groups`` held
    at its prior's value, from the free fit's posterior (the conditional mean: exact for a
    linear model; each group alone was solved): each alone may move the camera little, all
    together more. None without a covariance."""
    C = free.covariance
    sd = _camera_sd_m(answer)
    if C is None or sd is None:
        return None
    g = np.concatenate([grp.judged for grp in groups])
    delta = np.concatenate([free.parameters[grp.judged] - grp.prior_mean for grp in groups])
    cam = np.arange(StateIndex.camera_translation.start, StateIndex.camera_translation.stop)
    shift = C[np.ix_(cam, g)] @ np.linalg.pinv(C[np.ix_(g, g)]) @ delta   # (3,) m
    return float(np.linalg.norm(shift) * 1e3), float(np.max(np.abs(shift) / sd))


def _with_shift(d: PriorDecision, answer: Fit, other: Fit | None) -> PriorDecision:
    """``d`` with the camera shift to ``other`` (the group decided the other way), in mm, deg
    and the answer's 1-sigma on the worst axis."""
    if other is None:
        return d
    mm, deg = _camera_shift(answer, other)
    sd = _camera_sd_m(answer)
    delta = answer.hand_eye.T_mount_camera[:3, 3] - other.hand_eye.T_mount_camera[:3, 3]
    sigma = None if sd is None else float(np.max(np.abs(delta) / sd))
    return dataclasses.replace(d, camera_shift_mm=mm, camera_shift_deg=deg,
                               camera_shift_sigma=sigma)


def _camera_sd_m(fit: Fit) -> np.ndarray | None:
    """(3,) the camera position's 1-sigma (m) as the error bars give it: the fit's covariance,
    the arm's common-mode floor (:mod:`armcal.solver.arm_floor`) and the choice spread."""
    from armcal.solver.arm_floor import floor_covariance, floor_of

    if fit.covariance is None:
        return None
    cam = StateIndex.camera_translation
    var = np.diag(fit.covariance)[cam].copy()
    floor = floor_of(fit)
    if floor is not None:
        var += np.diag(floor_covariance(_params13(fit), fit.setup, floor, fit.tcp_centre_m))[cam]
    if fit.choice_covariance is not None:
        var += np.diag(fit.choice_covariance)[cam]
    return np.sqrt(np.maximum(var, 1e-300))


def _judge(fit: Fit, g: _Group) -> tuple[float | None, float | None, float | None]:
    """(largest pull in prior sigmas, largest posterior sd / prior sd, the move from the
    prior's value as a share of its 99 % chi-square point: > 1 is a move) of group ``g``
    (None: not measurable)."""
    if fit.covariance is None or g.prior_mean is None:
        return None, None, None
    value = fit.parameters[g.judged]
    C = fit.covariance[np.ix_(g.judged, g.judged)]
    post = np.sqrt(np.maximum(np.diag(C), 1e-300))
    delta = value - g.prior_mean
    moved = float(delta @ np.linalg.pinv(C) @ delta) / MOVED_CHI2_99[len(g.judged)]
    if g.prior_sd is None:
        return None, None, moved
    return (float(np.max(np.abs(value - g.prior_mean) / g.prior_sd)),
            float(np.max(post / g.prior_sd)), moved)


def _held_out_gain(problem, held: Fit, free: Fit, folds: int, seed: int
                   ) -> tuple[float, float] | None:
    """(held-out RMS held - free, its standard error), px, over the frames both used; None
    when cross-validation cannot run."""
    from armcal.solver.cross_validation import cross_validate

    if folds < 2:
        return None
    a = cross_validate(problem, held, folds=folds, seed=seed).per_frame_held_out_rms_px
    b = cross_validate(problem, free, folds=folds, seed=seed).per_frame_held_out_rms_px
    common = sorted(set(a) & set(b))
    if len(common) < 3:
        return None
    ea, eb = np.array([a[f] for f in common]), np.array([b[f] for f in common])
    rms_a, rms_b = float(np.sqrt(np.mean(ea ** 2))), float(np.sqrt(np.mean(eb ** 2)))
    d = ea ** 2 - eb ** 2  # paired, per frame (px^2); d(rms) = d(ms) / (2 rms)
    se = float(np.std(d, ddof=1) / np.sqrt(d.size) / (rms_a + rms_b))
    return rms_a - rms_b, se


def _camera_shift(a: Fit, b: Fit) -> tuple[float, float]:
    X, Y = a.hand_eye.T_mount_camera, b.hand_eye.T_mount_camera
    return (float(np.linalg.norm(X[:3, 3] - Y[:3, 3]) * 1e3),
            float(np.degrees(rotation_angle_between(X, Y))))


def _decision(g: _Group, judged, gain, held: bool, free: Fit, base: Fit) -> PriorDecision:
    pull, ratio, moved = judged
    mm, deg = _camera_shift(free, base)
    prior = "the prior's value" if g.prior_sd is not None else "the session's own estimate"
    if pull is not None and pull > PULL_SIGMAS:
        why = (f"the frames pull it {pull:.1f} prior sigmas from its prior (beyond "
               f"{PULL_SIGMAS:g}): held at the prior's value; refined, it would move the "
               f"camera {mm:.1f} mm / {deg:.2f} deg")
    elif ratio is not None and ratio >= DETERMINED_RATIO:
        why = (f"the frames do not determine it (posterior sd {ratio:.2f} of the prior's): "
               "held at the prior's value, the prior's spread in the error bars")
    elif moved is not None and moved <= 1.0:
        why = (f"the frames do not move it beyond their own noise ({moved:.2f} of the move "
               "that would be significant at 1 %): "
               f"held at {prior}; refined, it would move the camera {mm:.2f} mm / {deg:.3f} deg "
               "(in the error bars)")
    elif held:
        why = (f"refining it predicts frames left out worse ({gain[0]:+.3f} px, noise "
               f"{gain[1]:.3f} px): held at {prior}")
    else:
        measured = "not measured" if gain is None else \
            f"{gain[0]:+.3f} px, noise {gain[1]:.3f} px"
        why = ("the frames determine it" + (f" (posterior sd {ratio:.2f} of the prior's)"
                                            if ratio is not None else "")
               + f" and move it {moved:.1f} times beyond their noise (1 % level); held-out gain "
               f"{measured}: refined")
    return PriorDecision(g.name, "held" if held else "refined", why, pull, ratio,
                         None if gain is None else gain[0], None if gain is None else gain[1],
                         mm, deg)


def _params13(fit: Fit) -> np.ndarray:
    return np.concatenate([fit.parameters[StateIndex.transforms], [fit.hand_eye.square_size]])


def _shift_axes(a: Fit, b: Fit) -> np.ndarray:
    """(13,) from ``b`` to ``a``: translations (m), small-angle rotations about the parent
    axes (rad), the square size (m)."""
    d = np.zeros(13)
    for sl, Ta, Tb in ((StateIndex.camera, a.hand_eye.T_mount_camera, b.hand_eye.T_mount_camera),
                       (StateIndex.board, a.hand_eye.T_mount_board, b.hand_eye.T_mount_board)):
        d[sl][:3] = Ta[:3, 3] - Tb[:3, 3]
        d[sl.start + 3:sl.stop] = rotvec_from_matrix(Ta[:3, :3] @ Tb[:3, :3].T)
    d[StateIndex.scale] = a.hand_eye.square_size - b.hand_eye.square_size
    return d


def _choice_covariance(free: Fit, base: Fit, groups, held: set, decisions) -> np.ndarray | None:
    """(13, 13) spread of the choice, small-angle axes (module docstring)."""
    from armcal.solver.residuals import left_jacobian  # scipy: only when a group is held

    out = np.zeros((13, 13))
    C = free.covariance
    held_slots = [g.carried for g in groups if g.name in held]
    if held_slots and C is not None:
        g = np.concatenate(held_slots)
        Cgg = C[np.ix_(g, g)]
        Ctg = C[:N_TRANSFORMS_AND_SCALE][:, g]
        carried = Ctg @ np.linalg.pinv(Cgg) @ Ctg.T
        p = _params13(free)
        M = np.eye(13)
        M[3:6, 3:6] = left_jacobian(p[3:6])
        M[9:12, 9:12] = left_jacobian(p[9:12])
        out += M @ carried @ M.T
    plausible = any(d.decision == "held" and not d.pulled for d in decisions)
    if plausible and free is not base:
        s = _shift_axes(free, base)
        out += ALTERNATIVE_WEIGHT * np.outer(s, s)
    return out if np.any(out) else None
