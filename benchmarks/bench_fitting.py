"""Benchmark of the fitting package: depth solver, fits, uncertainty coverage.

Run from the repository root:  python benchmarks/bench_fitting.py [--quick] [--pipeline-only]
[--stated-noise-only]

Prints these tables side by side with their baselines:
1. final depth: evaluations per second (1e6 points, vectorised) and accuracy
   against the 50-digit mpmath table of the tests, for fitting.final_depth and
   a literal scipy.special.lambertw transcription of Eq. 3;
2. fits of one trial (5,000 samples): time and parameter error, fit_trial
   versus a plain scipy.optimize.curve_fit of Eq. 2;
3. coverage of the 1-sigma intervals of k and d1 over >= 300 seeded trials;
4. stop time: fitting.time_to_stop (quadrature) against the ODE with a growing
   horizon that it replaced (calls per second, wall and per CPU-second);
5. pulls (estimate - truth) / stderr of v0, k and d1 over >= 40 synthetic drops
   through the whole camera -> PIV -> fit pipeline (acquisition's synthetic
   camera, velocimetry.track, api.pipeline.fit_segment), for three error
   models on the same fits: the api's pipeline (the track's position noise
   propagated into the fit, ``fit_trial(segment_noise=...)`` with the
   segment's ``noise``), the same segment with the speed-noise inflation
   instead (the api before it) and the old white Jacobian covariance with
   the contact taken as exact; with the contact position's pull and the
   consistency test's false alarms on constant groups (``fit_trials`` with
   each segment's noise, as the api calls it). Two seed sets: 5a the
   table's own (7000+), 5b a check set (9000+) that no choice was made on;
   5c the tracks' actual errors against the truth (by distance moved and by
   time) beside the stated z_err and the track's stated error model
   (``Track.error_model``, which the api's fit uses), and the pulls under one
   fixed error model.
6. fitting-level drops whose track errors are drawn from a stated
   ``TrackNoise`` (tests/fitting/synth.py: stated_noise_drop, no camera):
   6a pulls with ``depth_err_cm`` and ``segment_noise`` both given and the
   errors' change with a 10x ``depth_err_cm``; 6b the joint consistency
   test's p-values over seeded groups of one (k, d1) (mean, KS against
   uniform, fractions below 0.05 and 0.01), the score test (today) beside
   the likelihood ratio on the inflation scale (before); 6c its power on
   groups whose k changes with the impact speed
   (``--stated-noise-only``, ``--consistency-groups``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import curve_fit
from scipy.special import lambertw
from scipy.stats import chi2 as chi2_dist
from scipy.stats import kstest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fitting import MEDIA, PROJECTILES, final_depth, fit_trial, predict_drag  # noqa: E402
from fitting import speed_at_depth, time_to_stop  # noqa: E402
from tests.fitting.conftest import load_reference  # noqa: E402
from tests.fitting.synth import DENSE, LIGHT, STATED_PARTS, random_case, stated_noise_drop  # noqa: E402
from tests.fitting.synth import synthetic_trial  # noqa: E402

G = 980.0


def literal_depth(v0, *, m, k, d1, g=G, f0=0.0):
    """Eq. 3 exactly as printed, with scipy's lambertw (the baseline)."""
    grav = g - f0 / m
    with np.errstate(all="ignore"):
        b = 2 * m * grav / (k * d1)
        arg = (2 * m * v0**2 - 2 * m * grav * d1 - k * d1**2) / (k * d1**2 * np.exp(1 + b))
        return d1 / 2 * (1 + b + lambertw(arg, 0).real)


def literal_speed(s, v0, k, d1, *, m):
    """Eq. 2 as printed (for curve_fit)."""
    with np.errstate(all="ignore"):
        e = np.exp(-2 * s / d1)
        w = v0**2 * e - k * d1 * s / m + (G * d1 + k * d1**2 / (2 * m)) * (1 - e)
    return np.sqrt(np.maximum(w, 0.0))


def _material_points(n, rng):
    params = []
    for p in PROJECTILES.values():
        for med in MEDIA.values():
            k, d1 = predict_drag(p, med)
            params.append((p.mass_g, k, d1))
    params = np.array(params)
    pick = params[rng.integers(len(params), size=n)]
    return rng.uniform(0, 400, n), pick[:, 0], pick[:, 1], pick[:, 2]


def depth_table(n_points):
    rng = np.random.default_rng(1)
    v0, m, k, d1 = _material_points(n_points, rng)
    rows = []
    for name, func in (("fitting.final_depth", final_depth), ("literal lambertw Eq. 3", literal_depth)):
        func(v0[:1000], m=m[:1000], k=k[:1000], d1=d1[:1000])
        t0 = time.perf_counter()
        func(v0, m=m, k=k, d1=d1)
        rate = n_points / (time.perf_counter() - t0)
        rows.append([name, rate])
    # accuracy on the mpmath table (finite positive depths with k > 0, d1 finite
    # for the literal form; every case for ours)
    table = load_reference()  # tests/fitting/data/force_law_reference.json (make_reference.py)
    rows_ref = [row for section in ("grid", "materials", "branch") for row in table[section]]
    cases = [(p["v0"], p["m"], p["k"], p["d1"], p["f0"]) for p, _, _ in rows_ref]
    ref = np.array([depth for _, depth, _ in rows_ref])
    par = np.array(cases)
    ok = np.isfinite(ref) & (ref > 0)
    for row, func in zip(rows, (final_depth, literal_depth)):
        got = func(par[:, 0], m=par[:, 1], k=par[:, 2], d1=par[:, 3], f0=par[:, 4])
        rel = np.abs(got[ok] - ref[ok]) / ref[ok]
        bad = ~np.isfinite(rel)
        row += [float(np.nanmax(np.where(bad, np.nan, rel))), int(bad.sum()),
                int((rel > 1e-13).sum()), int(ok.sum())]
    print(f"\n1. Final depth: {n_points:.0e} vectorised evaluations (material-like parameters),"
          f" accuracy on the {len(cases)}-case mpmath table ({int(ok.sum())} finite > 0 depths)")
    print(f"{'implementation':26s} {'evals/s':>12s} {'max rel err':>12s} {'NaN/inf':>8s} {'>1e-13':>8s}")
    for name, rate, err, nbad, nover, _ in rows:
        print(f"{name:26s} {rate:12.3e} {err:12.2e} {nbad:8d} {nover:8d}")
    # speed at 0, 0.1, 0.5, 0.9, 0.99 of the reference depth
    ours, literal = [], []
    for (v, mm, kk, dd, ff), (_, _, speeds) in zip(cases, rows_ref):
        for s, expected in speeds:
            if expected == 0:
                continue
            got = speed_at_depth(s, v, m=mm, k=kk, d1=dd, f0=ff)
            with np.errstate(all="ignore"):
                grav = G - ff / mm
                e = np.exp(-2 * s / dd)
                w = v**2 * e - kk * dd * s / mm + (grav * dd + kk * dd**2 / (2 * mm)) * (1 - e)
                lit = math.sqrt(w) if w >= 0 else math.nan
            ours.append(abs(got - expected) / expected)
            literal.append(abs(lit - expected) / expected)
    print(f"speed at 0-0.99 d on the same table ({len(ours)} points): "
          f"speed_at_depth max rel err {max(ours):.2e}; literal Eq. 2 max rel err "
          f"{np.nanmax(literal):.2e}, {int(np.sum(~np.isfinite(literal)))} NaN, "
          f"{int(np.sum(np.array(literal) > 1e-12))} above 1e-12")


def fit_table(n_trials, n_samples):
    rng = np.random.default_rng(2)
    ours, plain = [], []
    for _ in range(n_trials):
        v0, m, k, d1, noise = random_case(rng)
        depth, speed = synthetic_trial(rng, v0, m=m, k=k, d1=d1, noise_cm_s=noise, n_samples=n_samples)
        t0 = time.perf_counter()
        fit = fit_trial(depth, speed, m=m, speed_err_cm_s=noise, model="inertial+friction")
        ours.append((time.perf_counter() - t0, abs(fit.k / k - 1), abs(fit.d1 / d1 - 1), fit.success))
        # plain curve_fit of Eq. 2 from a rough guess (true values scaled by 1.5 / 0.7)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                popt, _ = curve_fit(lambda s, a, b, c, m=m: literal_speed(s, a, b, c, m=m), depth, speed,
                                    p0=(max(v0, 1.0) * 1.1, 1.5 * k, 0.7 * d1), sigma=np.full(depth.size, noise),
                                    absolute_sigma=True, maxfev=5000)
            ok = bool(np.all(np.isfinite(popt)))
            plain.append((time.perf_counter() - t0, abs(popt[1] / k - 1), abs(popt[2] / d1 - 1), ok))
        except (RuntimeError, ValueError):
            plain.append((time.perf_counter() - t0, math.nan, math.nan, False))
    print(f"\n2. One-trial fits: {n_trials} seeded trials, {n_samples} samples each "
          "(v0 0-400 cm/s, noise 0.1-1 cm/s, light and dense projectiles)")
    print(f"{'method':28s} {'ms/trial':>9s} {'med |dk/k|':>11s} {'max |dk/k|':>11s}"
          f" {'med |dd1/d1|':>13s} {'max |dd1/d1|':>13s} {'failed':>7s}")
    for name, rows in (("fitting.fit_trial", ours), ("curve_fit of Eq. 2", plain)):
        arr = np.array([r[:3] for r in rows], dtype=float)
        failed = sum(1 for r in rows if not r[3] or not np.isfinite(r[1]))
        print(f"{name:28s} {1e3 * np.median(arr[:, 0]):9.1f} {np.nanmedian(arr[:, 1]):11.2e} "
              f"{np.nanmax(arr[:, 1]):11.2e} {np.nanmedian(arr[:, 2]):13.2e} {np.nanmax(arr[:, 2]):13.2e} {failed:7d}")


def coverage_table(n_trials, n_samples):
    rng = np.random.default_rng(3)
    records = []
    for _ in range(n_trials):
        v0, m, k, d1, noise = random_case(rng)
        depth, speed = synthetic_trial(rng, v0, m=m, k=k, d1=d1, noise_cm_s=noise, n_samples=n_samples)
        dense = m / (math.pi / 6 * 2.54**3) > 5.0
        for model in ("inertial+friction", "auto"):
            fit = fit_trial(depth, speed, m=m, speed_err_cm_s=noise, model=model)
            lo_k, hi_k = fit.interval("k")
            lo_d, hi_d = fit.interval("d1")
            records.append((model, dense, noise > 0.3162, lo_k <= k <= hi_k, lo_d <= d1 <= hi_d,
                            abs(fit.v0 - v0) <= fit.stderr["v0"], fit.identifiable))
    print(f"\n3. Coverage of 1-sigma intervals over {n_trials} seeded synthetic trials "
          f"({n_samples} samples; binomial 1-sigma of a proportion at 300 trials: 0.027)")
    print(f"{'model':18s} {'subset':22s} {'n':>5s} {'k':>7s} {'d1':>7s} {'v0':>7s} {'d1 ident.':>10s}")
    for model in ("inertial+friction", "auto"):
        rows = [r for r in records if r[0] == model]
        subsets = [("all", rows), ("light projectiles", [r for r in rows if not r[1]]),
                   ("dense projectiles", [r for r in rows if r[1]]),
                   ("noise 0.1-0.32 cm/s", [r for r in rows if not r[2]]),
                   ("noise 0.32-1 cm/s", [r for r in rows if r[2]])]
        for label, sub in subsets:
            if not sub:
                continue
            cols = np.array([r[3:] for r in sub], dtype=float).mean(axis=0)
            print(f"{model:18s} {label:22s} {len(sub):5d} {cols[0]:7.3f} {cols[1]:7.3f} {cols[2]:7.3f} {cols[3]:10.3f}")


def stop_time_table(n_cases):
    """time_to_stop (quadrature of ds/u, ODE fallback) against the horizon-doubling ODE baseline."""
    from fitting._trajectory import _one_trajectory

    rng = np.random.default_rng(4)
    v0, m, k, d1 = _material_points(n_cases, rng)

    def ode_baseline(v, mm, kk, dd):
        horizon = 1.0
        for _ in range(60):
            *_, t_stop = _one_trajectory(np.array([0.0, horizon]), v, kk / mm, 1.0 / dd, G, with_stop=True)
            if math.isfinite(t_stop):
                return t_stop
            horizon *= 4.0
        return math.nan

    rows, answers = [], []
    for name, func in (("fitting.time_to_stop", lambda v, mm, kk, dd: float(
            time_to_stop(v, m=mm, k=kk, d1=dd))), ("ODE + horizon x4 (before)", ode_baseline)):
        wall, cpu = time.perf_counter(), time.process_time()
        answers.append([func(*row) for row in zip(v0, m, k, d1)])
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        rows.append((name, n_cases / wall, n_cases / cpu))
    rel = np.abs(np.array(answers[0]) / np.array(answers[1]) - 1)
    print(f"\n4. Stop time: {n_cases} material-like drops (max rel difference {np.nanmax(rel):.1e})")
    print(f"{'implementation':28s} {'calls/s wall':>13s} {'calls/CPU-s':>12s}")
    for name, wall_rate, cpu_rate in rows:
        print(f"{name:28s} {wall_rate:13.1f} {cpu_rate:12.1f}")


PIPELINE_PROJECTILES = ("steel_ball_2p54cm", "tungsten_carbide_ball", "steel_ball_1p27cm",
                        "steel_ball_5p08cm")
PIPELINE_HEIGHTS_CM = (3.0, 15.0, 50.0)
PIPELINE_OPTIONS = {"rows": 64, "cols": 16, "rod_width_px": 8.0, "frame_rate_hz": 20_000.0}
"""The demo's recording options (api.campaign.DEFAULT_RECORDING_OPTIONS)."""


def pipeline_drop(projectile, free_fall_cm, seed):
    """One exact force-law drop through camera -> track -> fit: pulls of three error models.

    ``propagated``: the api's pipeline (api.pipeline.fit_segment: the track's
    position noise propagated through the derivative filter, depths and
    contact); ``inflation``: the same segment fitted with the speed-noise
    inflation instead (the api before it); ``old``: the white Jacobian
    covariance of the given speed errors with the contact taken as exact.
    """
    import acquisition
    import fitting
    import velocimetry
    from api.pipeline import fit_segment, track_as_dict

    k, d1 = fitting.predict_drag(projectile, "glass_beads")
    recording = acquisition.synthetic_recording(projectile, "glass_beads", free_fall_cm=free_fall_cm,
                                                seed=seed, k=float(k), d1=float(d1), **PIPELINE_OPTIONS)
    result = velocimetry.track(recording.frames, timestamps_s=np.asarray(recording.timestamps_s),
                               cm_per_px=recording.meta["cm_per_px"], state_error_model=STATED_ERROR_MODEL[0])
    track = {**track_as_dict(result), "settings": result.settings}
    mass = recording.meta["sample"]["mass_g"]
    propagated, segment, impact = fit_segment(track, mass_g=mass, model="inertial+friction")
    if segment["noise"] is None:  # no position-noise model: the api fitted with the inflation
        propagated = None
    fit = fitting.fit_trial(segment["depth_cm"], segment["speed_cm_s"], m=mass,
                            speed_err_cm_s=segment["speed_err_cm_s"], model="inertial+friction",
                            depth_err_cm=segment["depth_err_cm"],
                            scale_rel_err=segment["scale_rel_err"])
    # the old error model: white Jacobian covariance of the given speed errors, exact contact
    plain = fitting.fit_trial(segment["depth_cm"], segment["speed_cm_s"], m=mass,
                              speed_err_cm_s=segment["speed_err_cm_s"], model="inertial+friction")
    white = 1.0 / math.sqrt(plain.noise_inflation)
    truth = recording.meta["truth"]
    true_contact = -float(np.asarray(truth["z_cm"])[0])  # z = 0 at the surface, track z from frame 0

    def pull(one, name, scale=1.0):
        if one is None:
            return math.nan
        return (getattr(one, name) - truth[{"v0": "v0_cm_s"}.get(name, name)]) / (one.stderr[name] * scale)

    pulls = {name: (pull(propagated, name), pull(fit, name), pull(plain, name, white))
             for name in ("v0", "k", "d1")}
    pulls["z_contact"] = ((impact["z_contact_cm"] - true_contact) / impact["z_contact_err_cm"],
                          math.nan, math.nan)
    trial = (segment["depth_cm"], segment["speed_cm_s"], segment["speed_err_cm_s"], segment["depth_err_cm"],
             segment["noise"])
    return pulls, trial, mass, segment["scale_rel_err"]


STATED_ERROR_MODEL = [True]
"""Whether table 5's tracks state velocimetry's error model, as the api's tracks do
(api.pipeline.track_recording); ``--without-stated-error-model``: not, so the api's fit fits a noise
model to each track's residuals instead (what it did before tracks stated their model)."""

PIPELINE_SEED_SETS = {"table": 7000, "check": 9000}
"""Seed bases of table 5: the table's own drops and a check set no choice was made on."""


def pipeline_pull_table(n_seeds, seed_set_name="table"):
    """Pulls of v0, k, d1 through camera -> PIV -> fit; consistency false alarms on the groups."""
    import fitting

    base = PIPELINE_SEED_SETS[seed_set_name]
    wall, cpu = time.perf_counter(), time.process_time()
    pulls, groups, failures = {}, [], []
    for seed_set in range(n_seeds):
        for j, projectile in enumerate(PIPELINE_PROJECTILES):
            group = []
            for i, height in enumerate(PIPELINE_HEIGHTS_CM):
                seed = base + 100 * seed_set + 10 * j + i
                try:
                    one, trial, mass, scale = pipeline_drop(projectile, height, seed)
                except Exception as error:  # a drop the pipeline cannot process: counted, named
                    failures.append(f"{seed} ({projectile}, {height:g} cm): {type(error).__name__}: {error}")
                    continue
                for name, values in one.items():
                    pulls.setdefault(name, []).append(values)
                group.append((trial, scale))
            if len(group) < 2:
                continue
            joint = fitting.fit_trials([t for t, _ in group], m=mass, model="inertial+friction",
                                       scale_rel_err=[s for _, s in group])
            groups.append(joint.consistency_pvalue)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    n = len(pulls["v0"])
    stated = "the tracks' stated error model" if STATED_ERROR_MODEL[0] else "no stated error model"
    print(f"\n5{'ab'[list(PIPELINE_SEED_SETS).index(seed_set_name)]}. Pulls (estimate - truth)/stderr "
          f"through camera -> PIV -> fit ({stated}), {seed_set_name} seeds ({base}+): {n} exact force-law drops"
          f" ({len(PIPELINE_PROJECTILES)} dense balls into glass beads from "
          f"{', '.join(f'{h:g}' for h in PIPELINE_HEIGHTS_CM)} cm, {n_seeds} seed sets; "
          f"{wall:.0f} s wall, {cpu:.0f} CPU-s). Honest errors: std 1 (target 0.8-1.25);"
          f" std of n Gaussian pulls +/- {1 / math.sqrt(2 * n):.2f}")
    if failures:
        print(f"{len(failures)} drops failed and are left out:\n  " + "\n  ".join(failures))
    print(f"{'':10s} {'propagated (api today)':>27s}   {'inflation (api before)':>22s}"
          f"   {'old model':>14s}")
    print(f"{'parameter':10s} {'mean':>8s} {'std':>6s} {'n':>4s}   {'mean':>8s} {'std':>6s} {'n':>4s}"
          f"   {'mean':>7s} {'std':>6s}")
    for name, values in pulls.items():
        arr = np.array(values, dtype=float)
        cells = []
        for col in range(3):
            good = arr[:, col][np.isfinite(arr[:, col])]
            cells.append((good.mean(), good.std(), good.size) if good.size else None)
        if name == "z_contact":  # the contact's own error (locate_impact), one column
            cells = [cells[0], None, None]

        def cell(c, width=8, with_n=True):
            if c is None:
                return f"{'-':>{width}s} {'-':>6s}" + (f" {'-':>4s}" if with_n else "")
            return f"{c[0]:{width}.2f} {c[1]:6.2f}" + (f" {c[2]:4d}" if with_n else "")

        print(f"{name:10s} {cell(cells[0])}   {cell(cells[1])}   {cell(cells[2], 7, False)}")
    p = np.array(groups)
    print(f"consistency test on the {p.size} constant groups (3 drops each, fit_trials as the api calls it): "
          f"{int((p < 0.05).sum())} with p < 0.05 (nominal {0.05 * p.size:.1f}), "
          f"{int((p < 0.01).sum())} with p < 0.01 (nominal {0.01 * p.size:.1f}); p mean {p.mean():.2f} "
          f"(uniform 0.50), KS against uniform p {kstest(p, 'uniform').pvalue:.2f}")


TRACK_ERROR_DISTANCES_PX = (1, 3, 10, 30, 100, 300)
TRACK_ERROR_LAGS = (1, 3, 10, 30, 100, 300)


def _track_error_drop(projectile, free_fall_cm, seed):
    """One table-5 drop's track, its actual position error against the truth and what it states."""
    import acquisition
    import fitting
    import velocimetry
    from api.pipeline import track_as_dict

    k, d1 = fitting.predict_drag(projectile, "glass_beads")
    recording = acquisition.synthetic_recording(projectile, "glass_beads", free_fall_cm=free_fall_cm,
                                                seed=seed, k=float(k), d1=float(d1), **PIPELINE_OPTIONS)
    result = velocimetry.track(recording.frames, timestamps_s=np.asarray(recording.timestamps_s),
                               cm_per_px=recording.meta["cm_per_px"], state_error_model=True)
    truth = recording.meta["truth"]
    z_true = np.asarray(truth["z_cm"], dtype=float)
    valid = np.asarray(result.valid, dtype=bool)
    cm_per_px = float(result.cm_per_px)
    error_px = (result.z_cm - (z_true - z_true[0]))[valid] / cm_per_px
    position_px = -(z_true - z_true[0])[valid] / cm_per_px
    third = np.diff(result.z_cm[valid], 3)
    white_cm = float(1.4826 * np.median(np.abs(third - np.median(third))) / math.sqrt(20.0))
    model = result.error_model
    stated = None
    if model is not None:  # velocimetry's stated covariance, in px
        stated = (model.white_err_cm[valid] / cm_per_px,
                  [(var / cm_per_px**2, length / cm_per_px)
                   for var, length in zip(model.corr_var_cm2, model.corr_length_cm)])
    return {"track": {**track_as_dict(result), "settings": result.settings}, "truth": truth,
            "mass_g": recording.meta["sample"]["mass_g"], "error_px": error_px, "position_px": position_px,
            "z_err_px": result.z_err_cm[valid] / cm_per_px, "white_cm": white_cm, "cm_per_px": cm_per_px,
            "stated": stated}


def _stated_difference_var(stated, position_px, i, j):
    """Sum over the pairs (i, j) of var(e_j - e_i) [px^2] under the track's stated error model."""
    white, parts = stated
    out = np.sum(white[i] ** 2 + white[j] ** 2)
    distance = np.abs(position_px[j] - position_px[i])
    for var, length in parts:
        out += np.sum(2.0 * var * -np.expm1(-distance / length))
    return float(out)


def _pairs_at_distance(position_px, mask, distance):
    """Sample pairs (i, j) both in ``mask`` whose true positions differ by ``distance`` (+-20 %, >= 0.3 px)."""
    i = np.flatnonzero(mask)
    j = np.searchsorted(position_px, position_px[i] + distance)  # monotone while moving
    keep = j < position_px.size
    i, j = i[keep], j[keep]
    keep = mask[j] & (np.abs(position_px[j] - position_px[i] - distance) <= max(0.2 * distance, 0.3))
    return i[keep], j[keep]


def _speed_classes(position_px):
    speed = np.abs(np.gradient(position_px))
    return {"fast (>1.5 px/frame)": speed > 1.5, "slow (0.2-1.5)": (speed > 0.2) & (speed <= 1.5)}


def _position_parts(drops):
    """White-free position structure of the drops' errors: a (1 - exp(-D/l1)) + b (1 - exp(-D/l2)) [px^2]."""
    from scipy.optimize import nnls

    distances = np.geomspace(1.0, 300.0, 12)
    sums, counts = np.zeros(distances.size), np.zeros(distances.size)
    for drop in drops:
        pos, err = drop["position_px"], drop["error_px"]
        white_px = drop["white_cm"] / drop["cm_per_px"]
        moving = np.abs(np.gradient(pos)) > 0.2
        for k, distance in enumerate(distances):
            i, j = _pairs_at_distance(pos, moving, distance)
            sums[k] += np.sum(0.5 * (err[j] - err[i]) ** 2 - white_px**2)
            counts[k] += i.size
    half = sums / np.maximum(counts, 1)
    use = (counts > 0) & (half > 0)
    distances, half = distances[use], half[use]
    best = None
    for l1 in np.geomspace(3.0, 100.0, 12):
        for l2 in np.geomspace(100.0, 3000.0, 10):
            design = np.column_stack([1 - np.exp(-distances / l1), 1 - np.exp(-distances / l2)])
            coef, rnorm = nnls(design / half[:, None], np.ones(distances.size))  # relative misfit
            if best is None or rnorm < best[0]:
                best = (rnorm, coef, l1, l2)
    _, (a, b), l1, l2 = best
    return float(a), float(l1), float(b), float(l2)


def _fixed_model(drop, parts):
    """A fitting.TrackNoise over the drop's valid samples: its white level and the fixed position parts."""
    import fitting

    a, l1, b, l2 = parts
    c = drop["cm_per_px"]
    z = np.asarray(drop["track"]["z_cm"], dtype=float)[np.asarray(drop["track"]["valid"], dtype=bool)]
    return fitting.TrackNoise(1.0, np.full(z.size, drop["white_cm"]), z, (a * c * c, b * c * c),
                              (l1 * c, l2 * c), ("position", "position"))


def track_error_table(n_seeds):
    """Table 5c: the tracks' actual position errors against the truth, and the fits under a fixed model.

    For the table-5 drops of both seed sets: the RMS difference of two
    frames' errors by the distance the rod moved between them and by the
    time between them, for moving frames in two speed classes, beside the
    stated ``z_err`` (independent per frame: sqrt(z_err_i^2 + z_err_j^2)).
    Then the pulls with one fixed error model per seed set (each track's
    white level from its third differences, plus position-correlated parts
    fitted to the *other* seed set's actual errors): what the api's fit gives
    when the slow error's size is stated rather than estimated from each
    track's own residuals (an oracle for velocimetry's error model).
    """
    from api.pipeline import fit_segment

    wall, cpu = time.perf_counter(), time.process_time()
    sets = {}
    for name, base in PIPELINE_SEED_SETS.items():
        sets[name] = [_track_error_drop(projectile, height, base + 100 * seed_set + 10 * j + i)
                      for seed_set in range(n_seeds)
                      for j, projectile in enumerate(PIPELINE_PROJECTILES)
                      for i, height in enumerate(PIPELINE_HEIGHTS_CM)]
    drops = [d for group in sets.values() for d in group]
    print(f"\n5c. Track position errors against the truth ({len(drops)} drops of 5a and 5b): RMS of "
          "e_j - e_i [mpx] for moving frames, by the distance moved between them (px) and by the time "
          "between them (frames), beside the stated z_err (independent per frame) and the track's "
          "stated error_model (white plus parts correlated along the rod)")
    pooled = [(np.mean(d["error_px"] ** 2), np.mean(d["z_err_px"] ** 2),
               np.mean(np.abs(d["error_px"]) <= d["z_err_px"])) for d in drops]
    pooled = np.array(pooled)
    print(f"z_err: RMS(actual) / RMS(z_err) pooled {math.sqrt(pooled[:, 0].sum() / pooled[:, 1].sum()):.2f}, "
          f"fraction within +-1 z_err {pooled[:, 2].mean():.2f}")
    for axis, steps in (("distance px", TRACK_ERROR_DISTANCES_PX), ("lag frames", TRACK_ERROR_LAGS)):
        print(f"{axis:22s}" + "".join(f"{step:>8d}" for step in steps))
        for label in _speed_classes(np.arange(3.0)):
            actual, stated, modelled = [], [], []
            for step in steps:
                num = den = num_stated = num_model = 0.0
                for drop in drops:
                    mask = _speed_classes(drop["position_px"])[label]
                    if axis == "distance px":
                        i, j = _pairs_at_distance(drop["position_px"], mask, step)
                    else:
                        i = np.flatnonzero(mask[:-step] & mask[step:])
                        j = i + step
                    e, z_err = drop["error_px"], drop["z_err_px"]
                    num += np.sum((e[j] - e[i]) ** 2)
                    num_stated += np.sum(z_err[i] ** 2 + z_err[j] ** 2)
                    if drop["stated"] is None:
                        num_model = math.nan
                    else:
                        num_model += _stated_difference_var(drop["stated"], drop["position_px"], i, j)
                    den += i.size
                actual.append(1e3 * math.sqrt(num / den) if den else math.nan)
                stated.append(1e3 * math.sqrt(num_stated / den) if den else math.nan)
                modelled.append(1e3 * math.sqrt(num_model / den) if den else math.nan)
            print(f"  {label:20s}" + "".join(f"{v:8.1f}" if math.isfinite(v) else f"{'-':>8s}" for v in actual))
            print(f"  {'  stated z_err':20s}" + "".join(f"{v:8.1f}" if math.isfinite(v) else f"{'-':>8s}"
                                                      for v in stated))
            print(f"  {'  error_model':20s}" + "".join(f"{v:8.1f}" if math.isfinite(v) else f"{'-':>8s}"
                                                     for v in modelled))
    print("pulls with one fixed error model (white from each track; position parts from the other set):")
    names = list(sets)
    for name, other in zip(names, names[::-1]):
        parts = _position_parts(sets[other])
        pulls = {"v0": [], "k": [], "d1": []}
        for drop in sets[name]:
            fit, _, _ = fit_segment(drop["track"], mass_g=drop["mass_g"], model="inertial+friction",
                                    noise_model=_fixed_model(drop, parts))
            for key, truth_key in (("v0", "v0_cm_s"), ("k", "k"), ("d1", "d1")):
                pulls[key].append((getattr(fit, key) - drop["truth"][truth_key]) / fit.stderr[key])
        print(f"  {name} seeds, parts from {other}: {parts[0] * 1e6:.0f} mpx^2 over {parts[1]:.0f} px + "
              f"{parts[2] * 1e6:.0f} mpx^2 over {parts[3]:.0f} px; "
              + ", ".join(f"{key} mean {np.mean(v):+.2f} std {np.std(v):.2f}" for key, v in pulls.items()))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(f"({wall:.0f} s wall, {cpu:.0f} CPU-s)")


STATED_PROJECTILE = "steel_ball_2p54cm"
STATED_SPEEDS_CM_S = tuple(math.sqrt(2.0 * G * h) for h in PIPELINE_HEIGHTS_CM)
STATED_K_SLOPE = 3e-4
"""Table 6c's speed-dependent k: k (1 + slope (v0 - v_mid) / v_mid), v_mid the 15 cm drop's speed."""


def _lr_statistic(joint):
    """The consistency statistic before the score test: the likelihood ratio on the inflation scale."""
    chi_sum = sum(f.chisqr for f in joint.per_trial)
    scale = np.average([f.noise_inflation for f in joint.per_trial], weights=[f.ndata for f in joint.per_trial])
    return max(joint.chisqr - chi_sum, 0.0) / scale


def stated_noise_table(n_groups):
    """Fitting-level drops whose track errors are drawn from a stated TrackNoise: 6a pulls with
    depth_err_cm and segment_noise both given, 6b the consistency test under the null, 6c its power."""
    import fitting

    m = PROJECTILES[STATED_PROJECTILE].mass_g
    k, d1 = (float(x) for x in predict_drag(STATED_PROJECTILE, "glass_beads"))
    wall, cpu = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(20261215)
    pulls, ratios = [], []
    for i in range(3 * max(n_groups // 7, 10)):
        drop = stated_noise_drop(rng, STATED_SPEEDS_CM_S[i % 3], m=m, k=k, d1=d1)
        depth, speed, speed_err, depth_err, noise = drop["trial"]
        fits = [fitting.fit_trial(depth, speed, m=m, speed_err_cm_s=speed_err, model="inertial+friction",
                                  depth_err_cm=err, segment_noise=noise) for err in (depth_err, 10.0 * depth_err)]
        pulls.append([(fits[0].v0 - drop["v0"]) / fits[0].stderr["v0"], (fits[0].k - k) / fits[0].stderr["k"],
                      (fits[0].d1 - d1) / fits[0].stderr["d1"]])
        ratios.append([fits[1].stderr[name] / fits[0].stderr[name] for name in ("v0", "k", "d1")])
    pulls, ratios = np.array(pulls), np.array(ratios)
    print(f"\n6. Seeded drops whose track errors are drawn from a stated TrackNoise (white 1e-4 cm plus "
          f"{len(STATED_PARTS)} parts along the rod: print, walk, origin), a linear contact, cubic speeds "
          f"(tests/fitting/synth.py: stated_noise_drop; {STATED_PROJECTILE} into glass beads from "
          f"{', '.join(f'{h:g}' for h in PIPELINE_HEIGHTS_CM)} cm)")
    print(f"6a. {len(pulls)} drops, depth_err_cm and segment_noise both given: pull std v0 {pulls[:, 0].std():.2f}, "
          f"k {pulls[:, 1].std():.2f}, d1 {pulls[:, 2].std():.2f} (target 0.8-1.25, +/- "
          f"{1 / math.sqrt(2 * len(pulls)):.2f}); stderr with a 10x depth_err_cm over with it: max "
          f"{np.abs(ratios - 1).max():.1e} from 1")
    rows = {}
    for name, slope in (("null", 0.0), ("power", STATED_K_SLOPE)):
        def k_at_speed(v0, slope=slope):
            return k * (1.0 + slope * (v0 - STATED_SPEEDS_CM_S[1]) / STATED_SPEEDS_CM_S[1])
        n = n_groups if name == "null" else max(n_groups // 5, 20)
        score, ratio, dof, errs = [], [], 0, []
        for _ in range(n):
            trials = [stated_noise_drop(rng, v0, m=m, k=k, d1=d1, k_at_speed=k_at_speed)["trial"]
                      for v0 in STATED_SPEEDS_CM_S]
            joint = fitting.fit_trials(trials, m=m, model="inertial+friction")
            dof = joint.consistency_dof
            score.append(joint.consistency_pvalue)
            ratio.append(float(chi2_dist.sf(_lr_statistic(joint), dof)))
            errs += [f.stderr["k"] for f in joint.per_trial]
        change = (k_at_speed(STATED_SPEEDS_CM_S[2]) - k_at_speed(STATED_SPEEDS_CM_S[0])) / np.median(errs)
        rows[name] = (n, np.array(score), np.array(ratio), dof, change)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(f"6b/6c. Consistency test of groups of 3 (fit_trials with each trial's segment noise), "
          f"p-values: score test (today) beside the likelihood ratio on the inflation scale (before); "
          f"{wall:.0f} s wall, {cpu:.0f} CPU-s")
    print(f"{'':40s} {'groups':>6s} {'dof':>4s} {'p mean':>7s} {'KS p':>8s} {'p<0.05':>7s} {'p<0.01':>7s}")
    for name, (n, score, ratio, dof, change) in rows.items():
        label = ("6b null (one k, d1)" if name == "null" else
                 f"6c k slope {STATED_K_SLOPE:g} ({change:.1f} k errors)")
        for method, p in (("score", score), ("LR", ratio)):
            print(f"{label + ', ' + method:40s} {n:6d} {dof:4d} {p.mean():7.3f} {kstest(p, 'uniform').pvalue:8.2g}"
                  f" {np.mean(p < 0.05):7.3f} {np.mean(p < 0.01):7.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke run)")
    parser.add_argument("--pipeline-only", action="store_true",
                        help="only tables 5a-5c (camera -> PIV -> fit pulls and the tracks' errors)")
    parser.add_argument("--without-stated-error-model", action="store_true",
                        help="table 5: velocimetry.track(state_error_model=False), so the api's fit fits a "
                             "noise model to each track's residuals (the api states it, as by default here)")
    parser.add_argument("--stated-noise-only", action="store_true",
                        help="only table 6 (fitting-level drops of stated noise: pulls with depth_err_cm and "
                             "segment_noise, the consistency test's p-values under the null and its power)")
    parser.add_argument("--consistency-groups", type=int, default=200,
                        help="table 6b's groups under the null (6c: a fifth of them, at least 20)")
    args = parser.parse_args(argv)
    STATED_ERROR_MODEL[0] = not args.without_stated_error_model
    if args.stated_noise_only:
        stated_noise_table(40 if args.quick else args.consistency_groups)
        return
    if not args.pipeline_only:
        print(f"light: {', '.join(LIGHT)}; dense: {', '.join(DENSE)}")
        depth_table(10**5 if args.quick else 10**6)
        fit_table(5 if args.quick else 30, 5000)
        coverage_table(30 if args.quick else 300, 1000)
        stop_time_table(50 if args.quick else 300)
    for name in PIPELINE_SEED_SETS:
        pipeline_pull_table(1 if args.quick else 4, name)
    track_error_table(1 if args.quick else 4)
    if not args.pipeline_only:
        stated_noise_table(40 if args.quick else args.consistency_groups)


if __name__ == "__main__":
    main()
