"""Benchmark of the fitting package: depth solver, fits, uncertainty coverage.

Run from the repository root:  python benchmarks/bench_fitting.py [--quick]

Prints three tables side by side with their baselines:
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
   table's own (7000+), 5b a check set (9000+) that no choice was made on.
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fitting import MEDIA, PROJECTILES, final_depth, fit_trial, predict_drag  # noqa: E402
from fitting import speed_at_depth, time_to_stop  # noqa: E402
from tests.fitting.conftest import load_reference  # noqa: E402
from tests.fitting.synth import DENSE, LIGHT, random_case, synthetic_trial  # noqa: E402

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
                               cm_per_px=recording.meta["cm_per_px"])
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
    print(f"\n5{'ab'[list(PIPELINE_SEED_SETS).index(seed_set_name)]}. Pulls (estimate - truth)/stderr "
          f"through camera -> PIV -> fit, {seed_set_name} seeds ({base}+): {n} exact force-law drops"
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
          f"{int((p < 0.01).sum())} with p < 0.01 (nominal {0.01 * p.size:.1f})")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke run)")
    args = parser.parse_args(argv)
    print(f"light: {', '.join(LIGHT)}; dense: {', '.join(DENSE)}")
    depth_table(10**5 if args.quick else 10**6)
    fit_table(5 if args.quick else 30, 5000)
    coverage_table(30 if args.quick else 300, 1000)
    stop_time_table(50 if args.quick else 300)
    for name in PIPELINE_SEED_SETS:
        pipeline_pull_table(1 if args.quick else 4, name)


if __name__ == "__main__":
    main()
