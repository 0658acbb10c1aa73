"""fit_trial and fit_trials: k, d1 (and f0) from speed versus depth (Eq. 2)."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ._constants import CONSISTENCY_LEVEL, G_CM_S2
from ._checks import check_finite, check_positive
from ._fit_core import STOP_SIGMAS, Problem, Trial, noise_estimate, solve_problem
from ._fit_scale import add_scale_covariance, check_scale_err, scale_errs_per_trial
from ._results import DragFit, JointDragFit
from ._segment_noise import SegmentNoise, model_slope, propagated_meat

__all__ = ["fit_trial", "fit_trials"]

_SINGLE_MODELS = ("auto", "inertial+friction", "friction")
_JOINT_MODELS = _SINGLE_MODELS + ("inertial+friction+f0", "friction+f0")
_MIN_SAMPLES = 5
_MIN_MOVING = 4  # samples above the stop cut: 3 parameters + 1 degree of freedom
_IDENTIFIABLE_SIGMAS = 2.0
_LOWER_BOUND_Z = 1.6448536269514722  # one-sided 95%


def _as_trial(depth_cm, speed_cm_s, speed_err_cm_s, index: int | None,
              depth_err_cm=None, segment_noise=None) -> tuple[Trial, np.ndarray]:
    where = "" if index is None else f" of trial {index}"
    name = "segment_noise" if index is None else f"segment_noise of trial {index}"
    if segment_noise is not None and not isinstance(segment_noise, SegmentNoise):
        raise TypeError(f"`{name}` must be a fitting.SegmentNoise (fitting.segment_noise), "
                        f"got {type(segment_noise).__name__}")
    if depth_err_cm is not None:
        depth_err_cm = float(check_positive(depth_err_cm, "depth_err_cm"))
    depth = check_finite(depth_cm, "depth_cm")
    speed = check_finite(speed_cm_s, "speed_cm_s")
    if depth.ndim != 1 or speed.shape != depth.shape:
        raise ValueError(f"`depth_cm` and `speed_cm_s`{where} must be 1-d of equal length, "
                         f"got {depth.shape} and {speed.shape}")
    if depth.size < _MIN_SAMPLES:
        raise ValueError(f"`depth_cm`{where} must have at least {_MIN_SAMPLES} samples, got {depth.size}")
    if speed_err_cm_s is None:
        err = np.full(depth.size, noise_estimate(speed))
        given = False
    else:
        err = np.broadcast_to(check_positive(speed_err_cm_s, "speed_err_cm_s"), depth.shape).astype(float)
        given = True
    if segment_noise is not None and segment_noise.size != depth.size:
        raise ValueError(f"`{name}` describes {segment_noise.size} samples, `depth_cm`{where} has "
                         f"{depth.size}")
    if segment_noise is not None:
        # the contact's error is inside the segment noise (its response and the track's model):
        # the offset's prior is its error relative to the segment, a given depth_err_cm (the
        # absolute contact error, with the origin's and the walk's parts that cancel in the
        # depths) is not counted again
        depth_err_cm = _segment_origin_err(segment_noise, depth)
    moving = speed > STOP_SIGMAS * err
    if moving.sum() < _MIN_MOVING:
        raise ValueError(f"`speed_cm_s`{where} has {int(moving.sum())} samples above {STOP_SIGMAS:g} "
                         f"speed errors; at least {_MIN_MOVING} are needed to fit the force law")
    return Trial(depth, speed, err, given, depth_err=depth_err_cm, noise=segment_noise), moving


def _segment_origin_err(noise: SegmentNoise, depth: np.ndarray) -> float:
    """The depth offset's prior width [cm] from a segment's noise (floored: a prior, not a constraint)."""
    err = noise.depth_origin_err_cm
    floor = 1e-9 * max(float(np.ptp(depth)), 1e-6)
    return float(err) if math.isfinite(err) and err > floor else floor


def _with_offsets(trials: list[Trial]) -> bool:
    """Depth offsets are nuisance parameters when every trial states its origin's error."""
    return all(t.depth_err is not None for t in trials)


def _initial_guess(problem: Problem, trials: list[Trial], masks, m: float, g: float, c0: float):
    """Harmonic (c = 0) linear least squares per trial: u^2 - 2 g s = v0^2 - kappa s^2."""
    ps, kappas = [], []
    for trial, mask in zip(trials, masks):
        s, u = trial.depth[mask], trial.speed[mask]
        if s.size >= 2:
            design = np.column_stack([np.ones_like(s), -s * s])
            (p, kappa), *_ = np.linalg.lstsq(design, u * u - 2.0 * g * s, rcond=None)
        else:
            p, kappa = float(np.max(trial.speed)) ** 2, 0.0
        depth = max(float(np.max(trial.depth)), 1e-6)
        if not kappa > 0:
            kappa = (2.0 * g * depth + max(p, 0.0)) / depth**2
        ps.append(p)
        kappas.append(kappa)
    x = [math.log(float(np.median(kappas)))]
    if problem.inertial:
        x.append(c0)
    if problem.with_f0:
        x.append(0.0)
    deltas = [0.0] * problem.n_trials if problem.offsets else []
    return np.array(x + ps + deltas, dtype=float)


def _model_masks(problem: Problem, trials: list[Trial], x: np.ndarray, m: float, g: float):
    """Keep samples whose model speed exceeds STOP_SIGMAS errors (fixed cut in depth)."""
    from ._fit_core import _w_and_grad

    ln_kappa, c, f0, ps = problem.unpack(x)
    deltas = problem.depth_offsets(x)
    masks = []
    for i, trial in enumerate(trials):
        w = _w_and_grad(trial.depth + deltas[i], ps[i], math.exp(ln_kappa), c, g - f0 / m, m)[0]
        masks.append(np.sqrt(np.maximum(w, 0.0)) > STOP_SIGMAS * trial.stop_err)
    return masks


class _Solution:
    """A solved variant on fixed masks, with chi2, covariance and information criteria."""

    def __init__(self, problem, trials, masks, result, m, g):
        self.problem, self.masks, self.result = problem, masks, result
        self.x = result.x
        self.chisqr = float(2.0 * result.cost)
        self.ndata = int(sum(int(mk.sum()) for mk in masks))
        self.nvarys = len(self.x)
        dof = max(self.ndata - self.nvarys, 1)
        # speed rows first, then one prior row per depth offset (fit_core.solve_problem)
        speed_fun, jac = result.fun[: self.ndata], result.jac
        self.redchi = float(speed_fun @ speed_fun) / dof
        self.estimated = not all(t.err_given for t in trials)
        sizes = [int(mk.sum()) for mk in masks]
        edges = np.concatenate([[0], np.cumsum(sizes)])
        taus = [integrated_autocorrelation(result.fun[a:b]) for a, b in zip(edges[:-1], edges[1:])]
        self.tau = float(np.average(taus, weights=np.maximum(sizes, 1)))
        self.inflation = _noise_inflation(self.redchi, dof, self.tau, self.estimated,
                                          min(sizes) if sizes else 1)
        self.propagated = any(t.noise is not None for t in trials)
        if self.propagated:
            self.covar = _propagated_covariance(self, trials, m, g)
        else:
            self.covar = _covariance(jac, self.ndata, self.inflation)
        self.set_reference(self.inflation)

    def set_reference(self, inflation: float) -> None:
        """Information criteria with chi2 divided by a common noise inflation."""
        scaled = self.chisqr / inflation
        self.aic = scaled + 2.0 * self.nvarys
        self.bic = scaled + self.nvarys * math.log(max(self.ndata, 1))


_TAU_THRESHOLD = 1.3


def _propagated_covariance(sol: "_Solution", trials: list[Trial], m: float, g: float) -> np.ndarray:
    """Sandwich covariance ``B (sum_i M_i) B`` with each trial's noise propagated from its track.

    ``B`` is the inverse information of the weighted fit as it was solved
    (the given weights, unit prior rows). A trial with a ``SegmentNoise``
    contributes ``Y Sigma Y'`` (:func:`fitting._segment_noise.propagated_meat`:
    the track's position noise through the derivative filter, the depths and
    the contact); one without contributes its rows' white information,
    scaled by the noise inflation (as :func:`_covariance`).
    """
    jac = sol.result.jac
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    scaled = jac / norms
    bread = np.linalg.pinv(scaled.T @ scaled)
    sizes = [int(mk.sum()) for mk in sol.masks]
    edges = np.concatenate([[0], np.cumsum(sizes)])
    meat = _noise_meat(sol, trials, scaled, edges, m, g)
    return (bread @ meat @ bread) / np.outer(norms, norms)


def _noise_meat(sol: "_Solution", trials: list[Trial], matrix: np.ndarray, edges, m: float,
                g: float) -> np.ndarray:
    """``sum_i M_i``: the covariance of ``matrix' r`` over the trials' noises.

    ``matrix`` has one row per residual (the speeds of trial i at
    ``edges[i]:edges[i + 1]``, then one depth-prior row per trial when the
    fit has offsets). A trial with a ``SegmentNoise`` contributes
    :func:`fitting._segment_noise.propagated_meat`; one without, its rows'
    white information scaled by the noise inflation.
    """
    problem = sol.problem
    ln_kappa, c, f0, ps = problem.unpack(sol.x)
    kappa, grav = math.exp(ln_kappa), g - f0 / m
    deltas = problem.depth_offsets(sol.x)
    meat = np.zeros((matrix.shape[1], matrix.shape[1]))
    for i, (trial, mask) in enumerate(zip(trials, sol.masks)):
        rows = matrix[edges[i]:edges[i + 1]]
        prior = matrix[edges[-1] + i:edges[-1] + i + 1] if problem.offsets else None
        if trial.noise is None:
            meat += sol.inflation * rows.T @ rows
            if prior is not None:
                meat += prior.T @ prior
            continue
        slope = model_slope(trial.depth[mask] + deltas[i], ps[i], kappa, c, grav, m)
        meat += propagated_meat(trial.noise, mask, rows, trial.err[mask], prior,
                                trial.depth_err if problem.offsets else None, slope)
    return meat


def _covariance(jac: np.ndarray, n_speed: int, inflation: float) -> np.ndarray:
    """Parameter covariance with the speed rows' noise scaled by ``inflation``, priors not.

    The first ``n_speed`` rows of ``jac`` are speed residuals, whose noise
    the residuals measured (level and correlation: ``inflation``); the rest
    are the depth offsets' Gaussian priors (the contact position's error
    from :func:`fitting.locate_impact`), which the speed residuals say
    nothing about. Scaling the whole covariance instead shrank a prior
    with the speed noise whenever inflation < 1 (through the camera
    pipeline 0.2-0.3 at 15-50 cm drops: the contact's error entered at half
    its size and the (ln k, 1/d1) errors of single trials came out 2x small
    across their correlation).
    """
    speed, prior = jac[:n_speed], jac[n_speed:]
    information = speed.T @ speed / inflation + prior.T @ prior
    try:
        return np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(information)



def integrated_autocorrelation(residual: np.ndarray) -> float:
    """Integrated autocorrelation time (Geyer's initial positive sequence), >= 1 typ.

    ``1 + 2 sum_k rho_k`` of the residual sequence in sample order: the factor
    by which correlated noise (smoothed velocimetry speeds) inflates the
    variance of a fitted parameter over the white-noise Jacobian estimate.
    """
    n = residual.size
    if n < 16:
        return 1.0
    r = residual - residual.mean()
    spectrum = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    if not acf[0] > 0:
        return 1.0
    acf = acf / acf[0]
    half = (n - 1) // 2
    pairs = acf[0:2 * half:2] + acf[1:2 * half:2]
    stop = np.flatnonzero(pairs <= 0)
    total = pairs[: stop[0] if stop.size else pairs.size].sum()
    return float(max(-1.0 + 2.0 * total, 1e-3))


def _noise_inflation(redchi: float, dof: int, tau: float, estimated: bool, n: int) -> float:
    """Covariance scale from the residuals: noise level (redchi) and correlation (tau).

    White residuals (tau within its white-noise scatter, about 4.7/sqrt(n)
    for Geyer's estimator: threshold max(1.3, 1 + 24/sqrt(n)), 5 sigma):
    errors given keep the plain Jacobian covariance unless redchi is
    significantly above 1 (3 sigma of a chi2/dof); estimated errors scale by
    max(redchi, 1). Correlated residuals (smoothed velocimetry speeds) show
    that the given errors are not the per-sample white errors the Jacobian
    assumes, so their level is estimated from the residuals too: the scale
    is redchi * tau whether redchi is above or below 1 (measured through the
    synthetic-camera pipeline: keeping a redchi < 1 out made the errors ~20%
    too large).
    """
    correlated = tau > max(_TAU_THRESHOLD, 1.0 + 24.0 / math.sqrt(max(n, 1)))
    if correlated:
        return max(redchi, 1e-12) * tau
    if estimated:
        return max(redchi, 1.0)
    if redchi > 1.0 + 3.0 * math.sqrt(2.0 / max(dof, 1)):
        return redchi
    return 1.0


def _solve_variant(problem, trials, masks, m, g, *, recut: bool, x_start=None):
    """Fit one variant; with ``recut`` the stop cut is re-derived from the first fit."""
    length = max(max(float(np.max(t.depth)) for t in trials), 1e-6)
    starts = [x_start] if x_start is not None else [
        _initial_guess(problem, trials, masks, m, g, c0) for c0 in ((0.0, 1.0 / length) if problem.inertial else (0.0,))
    ]
    best = None
    for x0 in starts:
        result, _ = solve_problem(problem, trials, masks, x0, m, g)
        if best is None or result.cost < best.cost:
            best = result
    if recut:
        new = _model_masks(problem, trials, best.x, m, g)
        masks = [mk if mk.sum() >= _MIN_MOVING else old for mk, old in zip(new, masks)]
        best, _ = solve_problem(problem, trials, masks, best.x, m, g)
    return _Solution(problem, trials, masks, best, m, g)


def _errors(sol: _Solution, m: float) -> dict:
    """stderr dict from the covariance of (ln kappa, c, f0, p_i)."""
    names = sol.problem.names
    var = dict(zip(names, np.sqrt(np.maximum(np.diag(sol.covar), 0.0))))
    ln_kappa, c, f0, ps = sol.problem.unpack(sol.x)
    k = math.exp(ln_kappa) * m
    out = {"ln_k": float(var["ln_kappa"]), "k": float(k * var["ln_kappa"])}
    if sol.problem.inertial:
        out["c"] = float(var["c"])
        out["d1"] = float(var["c"] / c**2) if c > 0 else math.inf
    else:
        out["c"] = 0.0
        out["d1"] = math.nan
    out["f0"] = float(var["f0"]) if sol.problem.with_f0 else 0.0
    v0_err, v0_sq_err = [], []
    for i, p in enumerate(ps):
        sp = float(var[f"p{i}"])
        v0_sq_err.append(sp)
        v0_err.append(sp / (2.0 * math.sqrt(p)) if p > sp**2 * 1e-4 and p > 0 else math.sqrt(sp))
    out["v0"], out["v0_sq"] = v0_err, v0_sq_err
    return out


def _summary(sol: _Solution, inertial_sol: _Solution | None, m: float):
    """Common fields of DragFit/JointDragFit from a chosen solution."""
    ln_kappa, c, f0, ps = sol.problem.unpack(sol.x)
    stderr = _errors(sol, m)
    ref = inertial_sol if inertial_sol is not None else sol
    c_ref = float(ref.problem.unpack(ref.x)[1]) if ref.problem.inertial else 0.0
    c_err = _errors(ref, m)["c"] if ref.problem.inertial else math.inf
    identifiable = bool(sol.problem.inertial and c_ref > _IDENTIFIABLE_SIGMAS * c_err)
    bound = max(c_ref, 0.0) + _LOWER_BOUND_Z * c_err
    d1_lower = 1.0 / bound if bound > 0 else math.inf
    d1 = 1.0 / c if (sol.problem.inertial and c > 0) else math.inf
    v0 = [math.sqrt(max(p, 0.0)) for p in ps]
    return dict(
        k=float(math.exp(ln_kappa) * m), d1=float(d1), f0=float(f0), c=float(c), v0=v0,
        stderr=stderr, covar=sol.covar, var_names=sol.problem.names, chisqr=sol.chisqr,
        redchi=sol.redchi, aic=sol.aic, bic=sol.bic, model=sol.problem.label,
        identifiable=identifiable, d1_lower=float(d1_lower),
        success=bool(sol.result.success), message=str(sol.result.message),
        nfev=int(sol.result.nfev), ndata=sol.ndata, nvarys=sol.nvarys,
        noise_inflation=float(sol.inflation), autocorrelation_time=float(sol.tau),
    )


def _choose(solutions: dict, *, physical_only: bool = False) -> str:
    """Lowest BIC, every chi2 scaled by the noise inflation of the fullest variant.

    With ``physical_only`` (``model="auto"``) a variant with f0 is a
    candidate only when its fitted f0 is > 0 (see :func:`_physical_f0`).
    """
    fullest = max(solutions.values(), key=lambda sol: sol.nvarys)
    for sol in solutions.values():
        sol.set_reference(fullest.inflation)
    allowed = [key for key, sol in solutions.items() if not physical_only or _physical_f0(sol)]
    return min(allowed, key=lambda key: solutions[key].bic)


def _physical_f0(sol: _Solution) -> bool:
    """Whether a variant's f0 is a stopping force (> 0), or it has no f0.

    f0 is the constant *stopping* force of de Bruyn & Behringer (the paper's
    Eq. 1 with ``g -> g - f0/m``): f0 < 0 would be the medium pulling the
    projectile in. Within one trial f0 is degenerate with d1, so across
    trials a free f0 is exactly a d1 that drifts with the impact speed, and
    it is strongly anti-correlated with k (about -0.9 for three impact
    speeds). Left free in the BIC choice, a negative f0 absorbed trials whose
    d1 disagree (the wood ball through the camera: f0 = -143 +/- 22 dyn) and
    moved the shared k by 4.6 of its errors outside every per-trial k. The
    paper also notes that no f0 makes a speed-dependent k, d1 constant.
    """
    if not sol.problem.with_f0:
        return True
    return bool(sol.problem.unpack(sol.x)[2] > 0.0)


def _check_model(model, allowed, where):
    if not isinstance(model, str) or model not in allowed:
        if isinstance(model, str) and model.endswith("f0") and where == "fit_trial":
            raise ValueError("`model` cannot include f0 for a single trial (f0 is degenerate with "
                             "d1 there); use fit_trials over several impact speeds")
        raise ValueError(f"`model` must be one of {list(allowed)}, got {model!r}")


def _single_fit(trial: Trial, first_mask, model: str, m: float, g: float,
                scale_rel_err: float = 0.0) -> DragFit:
    offsets = _with_offsets([trial])
    full = _solve_variant(Problem(True, False, 1, offsets), [trial], [first_mask], m, g, recut=True)
    solutions = {"inertial+friction": full}
    if model in ("auto", "friction"):
        solutions["friction"] = _solve_variant(Problem(False, False, 1, offsets), [trial], full.masks, m, g,
                                               recut=False)
    chosen = _choose(solutions) if model == "auto" else model
    sol = solutions[chosen]
    if scale_rel_err:
        add_scale_covariance(sol, [trial], [scale_rel_err], m, g)
    info = _summary(sol, full, m)
    stderr = dict(info["stderr"])
    stderr["v0"], stderr["v0_sq"] = stderr["v0"][0], stderr["v0_sq"][0]
    info["stderr"] = stderr
    info["v0"] = info["v0"][0]
    used = sol.masks[0]
    return DragFit(**info, n_excluded=int(used.size - used.sum()),
                   speed_err_estimated=not trial.err_given,
                   candidates={key: s.bic for key, s in solutions.items()}, used=used)


def fit_trial(depth_cm, speed_cm_s, *, m, speed_err_cm_s=None, model="auto", g=G_CM_S2,
              depth_err_cm=None, scale_rel_err=0.0, segment_noise=None) -> DragFit:
    """Fit k, d1 and v0 of Eq. 2 to one trial's speed versus depth.

    Parameters
    ----------
    depth_cm : (n,) ndarray of float, cm
        Depth below the contact point (``z_contact - z``).
    speed_cm_s : (n,) ndarray of float, cm/s
        Downward speed ``-v`` at those depths.
    m : float, g
        Projectile mass including rod.
    speed_err_cm_s : float or (n,) ndarray of float, cm/s, optional
        1-sigma speed errors; estimated from the data (second differences)
        when omitted. The speed residuals' noise is scaled by
        ``noise_inflation`` in the covariance: redchi (always when errors
        are estimated; when given, only if significantly > 1) times the
        residuals' integrated autocorrelation time when it exceeds 1.3
        (smoothed, correlated speeds). The depth origin's prior
        (``depth_err_cm``) is not scaled: the speeds say nothing about it.
    model : {"auto", "inertial+friction", "friction"}
        "friction" fixes d1 = inf; "auto" picks the lower BIC.
    g : float, cm/s^2
    depth_err_cm : float, cm, optional
        1-sigma uncertainty of the depth origin (``Impact.z_contact_err_cm``).
        When given, a depth offset is fitted as a nuisance parameter with
        that Gaussian prior, so the contact's error reaches k, d1 and v0 (an
        origin offset shifts the whole v(depth) curve: through the camera
        pipeline, ignoring it made joint (k, 1/d1) tests fail for ~40% of
        exact force-law drops). Not used with ``segment_noise``, which holds
        the contact's error already (see there).
    scale_rel_err : float, optional
        Relative 1-sigma uncertainty of the length scale of the data
        (``Track.scale_rel_err``): the true lengths are the measured ones
        times ``1 + eps``, ``eps ~ N(0, scale_rel_err^2)``, one eps for the
        whole trial (fully correlated across samples). Propagated into
        ``covar`` and ``stderr`` by ``J J^T scale_rel_err^2``, ``J`` the
        derivative of the estimates with respect to the scale (re-fits at
        ``1 +/- 1e-4``): to first order v0 and d1 scale with it, k barely.
        Default 0 (no scale error).
    segment_noise : SegmentNoise, optional
        How the depths and speeds were made from a position track
        (:func:`fitting.segment_noise`: the local-polynomial derivative
        filter, the contact position's response and the track's
        position-noise model from :func:`fitting.locate_impact`). When
        given, ``covar`` and ``stderr`` are that noise propagated through
        the fit (a sandwich ``B Y Sigma Y' B``, first order), replacing the
        ``noise_inflation`` scaling: filtered speeds are anti-correlated
        over the filter window (their noise integrates to position noise),
        which a white or tau-inflated model overstates 1.4-1.6x for k, d1
        and v0 through the camera pipeline, and the contact shares its
        error with the nearby depths. Without it, the inflation model.
        With it a depth offset is always fitted, its prior's width
        ``segment_noise.depth_origin_err_cm`` (the contact's error relative
        to the segment's positions) and ``depth_err_cm`` is not used: the
        contact's error is counted once, through its response in the noise
        (the prior row's error is ``-a.dz``, correlated with every depth's
        ``a.dz - dz[i]``), and the parts of the track's error common to the
        contact and the depths (the origin's, the slow walk's) cancel as
        they do in the depths. An absolute contact error as the prior's
        width (``Impact.z_contact_err_cm`` holds the origin's error) only
        weighted the fit worse: on seeded stated-noise drops a 10x too wide
        prior made the k errors 3.7x larger, honest but wasted.

    Returns
    -------
    DragFit

    Raises
    ------
    ValueError
        For mismatched, too short (< 5), NaN or infinite input, bad errors or
        mass, an unknown model, or a model with f0 (degenerate with d1 in one
        trial: use :func:`fit_trials`).

    Notes
    -----
    Weighted least squares in speed on the parameters ``ln(k/m)``,
    ``c = 1/d1`` (unbounded, so the Gaussian error stays honest near c = 0)
    and ``v0^2``. Samples whose model speed is below 5 errors (the
    ``sqrt(d - s)`` stop, where linearised errors fail) are excluded by a cut
    in depth. ``stderr["d1"]`` is the delta-method value; use
    ``DragFit.interval("d1")`` for the interval mapped from c. When c is
    consistent with 0 (``identifiable`` False) "auto" reports d1 = inf and
    ``d1_lower`` bounds it from below.

    Examples
    --------
    >>> import numpy as np
    >>> from fitting import final_depth, speed_at_depth
    >>> s = np.linspace(0.0, 0.9 * final_depth(200.0, m=70.0, k=6e4, d1=8.0), 200)
    >>> u = speed_at_depth(s, 200.0, m=70.0, k=6e4, d1=8.0)
    >>> fit = fit_trial(s, u, m=70.0, speed_err_cm_s=0.1)
    >>> bool(np.isclose(fit.k, 6e4, rtol=1e-6) and np.isclose(fit.d1, 8.0, rtol=1e-6))
    True
    """
    m = float(check_positive(m, "m"))
    g = float(check_positive(g, "g"))
    _check_model(model, _SINGLE_MODELS, "fit_trial")
    scale_rel_err = check_scale_err(scale_rel_err)
    trial, first_mask = _as_trial(depth_cm, speed_cm_s, speed_err_cm_s, None, depth_err_cm,
                                  segment_noise)
    return _single_fit(trial, first_mask, model, m, g, scale_rel_err)


def _own_dispersion(trials: list[Trial], masks, m: float, g: float):
    """Each trial's errors scaled by its own noise inflation (a first fit alone).

    Trials through the camera pipeline differ in noise level and correlation
    (measured: redchi 2-15, tau 12-27); with one common scale the joint fit
    weights them wrongly and the likelihood-ratio test compares chi2 of
    different scales (9 of 11 exact force-law groups "inconsistent"). With
    ``err * sqrt(inflation_i)`` every trial's residuals are on the unit
    scale, the joint covariance needs no further inflation (redchi * tau ~ 1)
    and the test statistic is chi2-distributed under the null. The stop cut
    and samples stay those of the first fit.
    """
    out, out_masks = [], []
    for trial, mask in zip(trials, masks):
        problem = Problem(True, False, 1, _with_offsets([trial]))
        alone = _solve_variant(problem, [trial], [mask], m, g, recut=True)
        scale = math.sqrt(alone.inflation) if math.isfinite(alone.inflation) else 1.0
        out.append(Trial(trial.depth, trial.speed, trial.err * scale, trial.err_given,
                         cut_err=trial.stop_err, depth_err=trial.depth_err, noise=trial.noise))
        out_masks.append(alone.masks[0])
    return out, out_masks


def _score_statistic(sol: _Solution, trials: list[Trial], m: float, g: float, dof: int) -> float:
    """Consistency statistic ~ chi2(dof) under the trials' stated noise (a score test).

    The per-trial model adds, for each trial, its own (ln kappa, c) columns
    (the shared ones restricted to its rows); ``Q`` spans the ``dof``
    directions of those that the shared model's columns do not. To first
    order the shared fit's weighted residuals there, ``z = Q' r``, are the
    noise's projection (the shared fit removes only its own column
    space), so ``z' Cov(z)^-1 z`` is chi2(dof) with ``Cov(z)`` the noise
    propagated into ``z``: through each trial's ``SegmentNoise`` (filter,
    depths, contact, as the covariances) or, for a trial without, its
    rows' white information scaled by the noise inflation. Fitted speeds
    are filtered positions: their noise is anti-correlated over the
    filter, and the smooth directions a change of k or d1 makes hold far
    less of it than the residuals' overall level (the likelihood ratio
    ``chi2(shared) - sum chi2(per trial)`` scaled by redchi x tau):
    measured on seeded groups of stated-noise drops, that statistic
    averaged 0.18 for 4 degrees of freedom (p-values mean 0.995).
    """
    problem = sol.problem
    jac, res = sol.result.jac, sol.result.fun
    sizes = [int(mk.sum()) for mk in sol.masks]
    edges = np.concatenate([[0], np.cumsum(sizes)])
    own = [0, 1] if problem.inertial else [0]
    extra = np.zeros((jac.shape[0], len(own) * problem.n_trials))
    for i in range(problem.n_trials):
        rows = slice(edges[i], edges[i + 1])
        for j, col in enumerate(own):
            extra[rows, len(own) * i + j] = jac[rows, col]
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    u, sv, _ = np.linalg.svd(jac / norms, full_matrices=False)
    u = u[:, sv > sv[0] * 1e-10] if sv.size and sv[0] > 0 else u[:, :0]
    extra -= u @ (u.T @ extra)
    lengths = np.linalg.norm(extra, axis=0)
    lengths[lengths == 0] = 1.0
    q = np.linalg.svd(extra / lengths, full_matrices=False)[0][:, :dof]
    z = q.T @ res
    cov = _noise_meat(sol, trials, q, edges, m, g)
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    keep = values > max(values.max(), 0.0) * 1e-12
    if not keep.any():
        return 0.0
    proj = vectors[:, keep].T @ z
    return float(np.sum(proj * proj / values[keep]))


def fit_trials(trials, *, m, model="auto", g=G_CM_S2, scale_rel_err=0.0) -> JointDragFit:
    """Joint fit over trials of one projectile and medium: k, d1 shared, v0 per trial.

    Parameters
    ----------
    trials : sequence of (depth_cm, speed_cm_s, speed_err_cm_s or None[, depth_err_cm[, segment_noise]])
        Each as in :func:`fit_trial` (cm, cm/s, cm/s; the optional fourth
        element is the depth origin's 1-sigma error [cm] or None, used when
        every trial has it (not for a trial with a segment noise, whose
        own contact error is the prior's width); the optional fifth a :class:`SegmentNoise` or
        None, whose trial's noise is then propagated into the covariances
        as in ``fit_trial(segment_noise=...)`` and into the consistency
        test, then a score test whitened by that noise: see
        :class:`JointDragFit`). Each trial's errors are first scaled by its own noise
        inflation (a fit of that trial alone), so trials of different noise
        level and correlation are weighted and tested on one scale.
    m : float, g
    model : {"auto", "inertial+friction", "friction", "inertial+friction+f0", "friction+f0"}
        "auto" chooses by BIC; f0 enters only when BIC prefers it and its
        fitted value is a stopping force (f0 > 0): a free f0 is, across
        trials, a d1 drifting with impact speed, anti-correlated with k
        (about -0.9), and an f0 < 0 used to absorb trials whose d1 disagree
        and drag the shared k outside every per-trial k (issue 15.4).
    g : float, cm/s^2
    scale_rel_err : float or sequence of float, optional
        Relative 1-sigma scale uncertainty of each trial's lengths (one
        value for all, or one per trial), as in :func:`fit_trial`; the
        trials' scale errors are independent of each other. Propagated into
        the shared fit's and each per-trial fit's covariance; the
        consistency test is on the speed residuals alone (a common scale
        error moves a trial's v(depth) as a whole and is not tested).

    Returns
    -------
    JointDragFit
        Shared parameters, per-trial fits and the consistency test.

    Raises
    ------
    ValueError
        For an empty sequence, malformed trials (message names the trial) or
        an unknown model.

    Notes
    -----
    For one trial the joint fit equals :func:`fit_trial` (f0 is then not
    allowed). The per-trial fits use "inertial+friction" (or "friction" when
    the joint model has no inertial term) on the joint fit's samples, so the
    likelihood-ratio consistency test compares like with like.
    """
    m = float(check_positive(m, "m"))
    g = float(check_positive(g, "g"))
    _check_model(model, _JOINT_MODELS, "fit_trials")
    try:
        items = list(trials)
    except TypeError:
        raise TypeError("`trials` must be a sequence of (depth_cm, speed_cm_s, speed_err_cm_s)") from None
    if not items:
        raise ValueError("`trials` must hold at least one trial")
    parsed, masks = [], []
    for i, item in enumerate(items):
        if len(item) not in (3, 4, 5):
            raise ValueError(f"trial {i} of `trials` must be (depth_cm, speed_cm_s, speed_err_cm_s or None)"
                             " or with a fourth element depth_err_cm (and a fifth, segment_noise)")
        trial, mask = _as_trial(*item[:3], i, item[3] if len(item) >= 4 else None,
                                item[4] if len(item) == 5 else None)
        parsed.append(trial)
        masks.append(mask)
    n = len(parsed)
    scale_errs = scale_errs_per_trial(scale_rel_err, n)
    if n == 1 and "f0" in model:
        raise ValueError("`model` cannot include f0 for a single trial (f0 is degenerate with d1)")
    parsed, masks = _own_dispersion(parsed, masks, m, g)
    if model == "auto":
        variants = [(True, False), (False, False)] + ([(True, True), (False, True)] if n > 1 else [])
    else:
        variants = [("inertial" in model, model.endswith("f0"))]
    offsets = _with_offsets(parsed)
    full = _solve_variant(Problem(True, False, n, offsets), parsed, masks, m, g, recut=True)
    solutions = {full.problem.label: full}
    for inertial, with_f0 in variants:
        problem = Problem(inertial, with_f0, n, offsets)
        if problem.label not in solutions:
            solutions[problem.label] = _solve_variant(problem, parsed, full.masks, m, g, recut=False)
    chosen = _choose({key: solutions[Problem(a, b, n).label] for key, (a, b) in
                      ((Problem(a, b, n).label, (a, b)) for a, b in variants)},
                     physical_only=model == "auto")
    sol = solutions[chosen]
    if any(scale_errs):
        add_scale_covariance(sol, parsed, scale_errs, m, g)
    info = _summary(sol, full, m)
    # per-trial fits (no f0: degenerate with d1 in one trial) on the same samples
    per_trial, chi_sum, n_per_trial_params, inflations = [], 0.0, 0, []
    for i, trial in enumerate(parsed):
        problem = Problem(sol.problem.inertial, False, 1, offsets)
        x0 = np.concatenate([sol.x[: 1 + int(problem.inertial)], sol.x[sol.problem.p_index(i)][None],
                             sol.problem.depth_offsets(sol.x)[i:i + 1] if offsets else []])
        single = _solve_variant(problem, [trial], [full.masks[i]], m, g, recut=False, x_start=x0)
        chi_sum += single.chisqr
        n_per_trial_params += single.nvarys
        inflations.append((single.inflation, single.ndata))
        if scale_errs[i]:
            add_scale_covariance(single, [trial], [scale_errs[i]], m, g)
        fit_info = _summary(single, single if problem.inertial else None, m)
        stderr = dict(fit_info["stderr"])
        stderr["v0"], stderr["v0_sq"] = stderr["v0"][0], stderr["v0_sq"][0]
        fit_info["stderr"], fit_info["v0"] = stderr, fit_info["v0"][0]
        used = full.masks[i]
        per_trial.append(DragFit(**fit_info, n_excluded=int(used.size - used.sum()),
                                 speed_err_estimated=not trial.err_given, used=used))
    # shared (chosen) model against independent per-trial fits
    dof = max(n_per_trial_params - sol.nvarys, 0)
    if dof > 0 and any(t.noise is not None for t in parsed):
        stat = _score_statistic(sol, parsed, m, g, dof)
    else:
        # likelihood ratio, F-test style: the noise scale from the unrestricted (per-trial) fits
        alt_inflation = float(np.average([a for a, _ in inflations], weights=[max(b, 1) for _, b in inflations]))
        stat = max(sol.chisqr - chi_sum, 0.0) / alt_inflation
    pvalue = float(chi2_dist.sf(stat, dof)) if dof > 0 else 1.0
    info["v0"] = tuple(info["v0"])
    info["stderr"]["v0"] = tuple(info["stderr"]["v0"])
    info["stderr"]["v0_sq"] = tuple(info["stderr"]["v0_sq"])
    return JointDragFit(**info, per_trial=per_trial, consistent=bool(pvalue >= CONSISTENCY_LEVEL),
                        consistency_chisqr=float(stat), consistency_dof=int(dof),
                        consistency_pvalue=pvalue,
                        candidates={key: s.bic for key, s in solutions.items()})
