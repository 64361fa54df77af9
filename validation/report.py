#!/usr/bin/env python3
"""Evaluates the validation runs of validation/run.sh and writes validation/report.md.

Usage: report.py MODE OUT_DIR. Exit status 1 if an engine check fails (comparisons with the
seed are reported, pass or fail). Standard library only.

Run on validation/out/MODE it also keeps what the report is computed from in
validation/tables-MODE/ (the collected tables, fits and specs, the timings, and in
derived.json what it read out of the run directories: the relaxation decays, the backends'
summaries, the machine), which is committed; `report.py MODE validation/tables-MODE` then
rebuilds the same report without the runs.
"""
import csv
import json
import math
import os
import sys

mode, out = sys.argv[1], sys.argv[2]
quick = mode == "quick"
HERE = os.path.dirname(os.path.abspath(__file__))
TABLES = os.path.join(HERE, f"tables-{mode}")
rebuild = os.path.abspath(out) == os.path.abspath(TABLES)
# What the report reads out of run directories, by key: computed here, or read back from the
# committed tables when rebuilding.
# The values saved with the tables: all of them when rebuilding; after `run.sh --stage NAME`
# (which copies derived.json into the out directory) those of the stages not rerun, whose run
# directories are absent. Only the values this report uses are saved again.
derived, saved = {}, {}
_saved = os.path.join(TABLES if rebuild else out, "derived.json")
if rebuild or os.path.exists(_saved):
    with open(_saved) as f:
        saved = json.load(f)


def derive(key, compute):
    if key not in derived:
        if rebuild:
            derived[key] = saved[key]
        else:
            try:
                derived[key] = compute()
            except OSError:
                if key not in saved:
                    raise
                derived[key] = saved[key]
    return derived[key]

# (check, quantity, expected, measured, distance, passed, gating). A gating check tests the
# engine against exact theory or an exact invariance (it fails the suite, and CI); the others
# compare with the seed's numbers (validation/seed-figures.md) or the theory of the flow
# regimes and are reported, pass or fail.
rows = []
# Pass when |measured - expected| <= K combined standard errors (fixed before any run).
K = 2.0

# The seed's numbers, with their errors (reading errors where the seed gives none) and where
# they come from in validation/seed-figures.md.
SEED = {
    "phi_J(1.0)": (0.6370, 0.0017, "seed-figures 1, collapse"),
    "beta(1.0)": (2.40, 0.30, "seed-figures 1, collapse"),
    "phi_J(1.3)": (0.7139, 0.0017, "seed-figures 1, collapse"),
    "beta(1.3)": (3.89, 0.20, "seed-figures 1, collapse"),
    "O_0 peak(1.3)": (0.541, 0.003, "seed-figures 4, gamma_dot 1e-4"),
    "O_0 peak phi(1.3)": (0.640, 0.005, "seed-figures 4, gamma_dot 1e-4"),
    "phi_J relax(1.2)": (0.705, 0.002, "seed-figures 5, graphical"),
    "beta relax(1.2)": (4.16, 0.004, "seed-figures 5, fit error"),
    "tau(0.675)": (5.4e3, 0.5e3, "seed-figures 5, one realisation, N = 16384"),
    "p_el/p": (1.0, 0.001, "seed-figures 3: 1 within 0.1 % for 0.59 <= phi <= 0.74"),
}


def add(check, quantity, expected, measured, passed, distance=None, gating=False):
    rows.append((check, quantity, expected, measured, distance, bool(passed), gating))


def compare(check, quantity, expected, measured, gating=False):
    """A measured (value, error) against an expected (value, error, source): the distance in
    combined errors, passing within K of them."""
    (e, ee, src), (m, me) = expected, measured
    s = math.hypot(ee, me)
    d = abs(m - e) / s if s > 0 else (0.0 if m == e else math.inf)
    ok = math.isfinite(m) and d <= K
    add(check, quantity, f"{e:.4g} ± {ee:.2g} ({src})", f"{m:.4g} ± {me:.2g}", ok, d, gating)


def gating(check, quantity, expected, measured, passed):
    add(check, quantity, expected, measured, passed, distance=None, gating=True)


def table(name):
    path = os.path.join(out, name + ".csv")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        out_rows = []
        for r in csv.DictReader(f):
            for k, v in list(r.items()):
                try:
                    r[k] = float(v)
                except (TypeError, ValueError):
                    pass
            out_rows.append(r)
        return out_rows

# 1. Exact solutions.
with open(os.path.join(out, "exact.json")) as f:
    for r in json.load(f)["rows"]:
        m = r["measured"]
        gating("1 exact", r["quantity"], f"{r['expected']:.6g} ({r['tolerance']})", "NaN" if m is None else f"{m:.6g}", r["pass"])

# 2. Sphere limit. Errors from the spread over independent seeds: for exact spheres the
# orientations only turn with the spins, so the initial orientations are never forgotten and
# the block errors of one run underestimate the uncertainty of O_k.
def over_seeds(rs, q):
    v = [r[q] for r in rs]
    m = sum(v) / len(v)
    if len(v) < 2:
        return {q: m, q + "_err": rs[0][q + "_err"]}
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
    return {q: m, q + "_err": sd / math.sqrt(len(v))}


sph = table("sphere")
for phi in sorted({r["phi"] for r in sph}):
    groups = {}
    for r in sph:
        if r["phi"] == phi:
            groups.setdefault(r["alpha"], []).append(r)
    if len(groups) != 2:
        gating("2 sphere limit", f"phi = {phi}", "both alphas", "missing runs", False)
        continue
    (a1, ra), (a2, rb) = sorted(groups.items())
    for q in ["p", "z"]:
        a, b = over_seeds(ra, q), over_seeds(rb, q)
        compare("2 sphere limit", f"{q}(alpha={a2}) = {q}(alpha={a1}), phi = {phi}, {len(ra)} seeds", (a[q], a[q + "_err"], f"alpha = {a1}"), (b[q], b[q + "_err"]), gating=True)
    for al, rs in ((a1, ra), (a2, rb)):
        for q in ["o_flow", "o_gradient", "o_vorticity"]:
            r = over_seeds(rs, q)
            # Near-spheres barely turn, so each run keeps most of its N random initial
            # orientations: 1/3 is expected only up to the noise of N * seeds independent
            # uniform axes, sqrt(var(u_k^2) / (N seeds)) with var(u_k^2) = 4/45. The error is
            # the larger of that and the spread over seeds (a spread of four values can
            # come out arbitrarily small).
            floor = math.sqrt(4 / 45 / (sum(int(x["n"]) for x in rs)))
            r[q + "_err"] = max(r[q + "_err"], floor)
            compare("2 sphere limit", f"{q}, alpha = {al}, phi = {phi}", (1 / 3, 0.0, "isotropy"), (r[q], r[q + "_err"]), gating=True)

# 3. Rheological transition.
rh = table("rheology")
phis = sorted({r["phi"] for r in rh})
rates = sorted({r["shear_rate"] for r in rh})
if len(rates) >= 2 and len(phis) >= 2:
    lo, hi = rates[0], rates[-1]
    slope = {}
    for phi in phis:
        a = next(r for r in rh if r["phi"] == phi and r["shear_rate"] == lo)
        b = next(r for r in rh if r["phi"] == phi and r["shear_rate"] == hi)
        slope[phi] = math.log(b["p"] / a["p"]) / math.log(hi / lo)
    # The flow exponent s = d ln p / d ln gamma_dot between the lowest and highest rate, with
    # its error from those of p: Bagnold (s = 2) below the contact onset, Newtonian (s = 1)
    # above it (theory of the two regimes, seed section 2.1.1), at the lowest and highest phi.
    def exponent(phi):
        a = next(r for r in rh if r["phi"] == phi and r["shear_rate"] == lo)
        b = next(r for r in rh if r["phi"] == phi and r["shear_rate"] == hi)
        err = math.hypot(a["p_err"] / a["p"], b["p_err"] / b["p"]) / math.log(hi / lo)
        return slope[phi], err
    compare("3 rheology", f"Bagnold exponent at phi = {phis[0]}, gamma_dot {lo:g}..{hi:g}", (2.0, 0.0, "Bagnold regime"), exponent(phis[0]))
    compare("3 rheology", f"Newtonian exponent at phi = {phis[-1]}, gamma_dot {lo:g}..{hi:g}", (1.0, 0.0, "Newtonian regime"), exponent(phis[-1]))
    if not quick:
        # The seed's z band (1.0 <= alpha <= 1.3, gamma_dot = 5e-5) at the densities it gives.
        band = {0.52: (0.10, 0.15), 0.56: (0.6, 0.75), 0.58: (2.7, 2.9), 0.59: (3.5, 4.1), 0.60: (4.35, 4.7)}
        for phi, (zl, zh) in band.items():
            r = next((r for r in rh if abs(r["phi"] - phi) < 1e-9 and r["shear_rate"] == lo), None)
            if r is not None:
                compare("3 rheology", f"z at phi = {phi}, gamma_dot = {lo:g}", ((zl + zh) / 2, (zh - zl) / 2, "seed-figures 3, band over alpha"), (r["z"], r["z_err"]))
        for phi, q, (vl, vh) in [(0.52, "B_p", (11, 14)), (0.54, "B_p", (35, 62)), (0.60, "eta_p", (0.96, 1.09))]:
            for g in rates:
                r = next((r for r in rh if abs(r["phi"] - phi) < 1e-9 and r["shear_rate"] == g), None)
                if r is not None:
                    compare("3 rheology", f"{q} at phi = {phi}, gamma_dot = {g:g}", ((vl + vh) / 2, (vh - vl) / 2, "seed-figures 3, range over gamma_dot"), (r[q], r[q + "_err"]))

# 4. Critical scaling (collapse).
for a in ["1.3", "1.0"]:
    path = os.path.join(out, f"collapse-{a}.json")
    if os.path.exists(path):
        with open(path) as f:
            c = json.load(f)
        pj, b = c["phi_J"], c["beta"]
        how = "quick protocol (rates 1e-3..1e-2)" if quick else "gamma_dot 1e-4..1e-3"
        compare("4 scaling", f"collapse alpha = {a}: phi_J, {how}", SEED[f"phi_J({a})"], (pj["value"], pj["error"]))
        compare("4 scaling", f"collapse alpha = {a}: beta, {how}, chi2/dof {c['stats']['chi2_per_dof']:.2f}", SEED[f"beta({a})"], (b["value"], b["error"]))
    elif os.path.exists(os.path.join(out, f"collapse-{a}.failed")):
        add("4 scaling", f"collapse alpha = {a}", "a converged fit", "fit failed (see commands)", False)

# 5. Orientation.
sc = table("scaling")
for a in sorted({r["alpha"] for r in sc if r["alpha"] != 1.0}):
    sel = sorted([r for r in sc if r["alpha"] == a and r["shear_rate"] == min(x["shear_rate"] for x in sc)], key=lambda r: r["phi"])
    # The O_0 peak: the densest of the largest values (its error the run's), and where.
    of = [r["o_flow"] for r in sel]
    k = of.index(max(of))
    g = sel[k]["shear_rate"]
    if a == 1.3:
        compare("5 orientation", f"O_0 peak height, alpha = {a}, gamma_dot = {g:g}", SEED["O_0 peak(1.3)"], (of[k], sel[k]["o_flow_err"]))
        # The position's error: half the density spacing around the peak.
        dphi = min(abs(sel[j]["phi"] - sel[k]["phi"]) for j in range(len(sel)) if j != k) / 2
        compare("5 orientation", f"O_0 peak position, alpha = {a}, gamma_dot = {g:g}", SEED["O_0 peak phi(1.3)"], (sel[k]["phi"], dphi))
# (The seed's finite-N floor of S2 is that of one snapshot; S2 here diagonalises the order tensor
# averaged over samples, whose floor is lower, so the two are not compared.)

# 6. Relaxation.
# The critical window starts at phi = 0.62 (run.sh passes --phi-min 0.62 to the fit): below
# it, the pressure left after the drive stops decays through rare collisions of a loose
# packing, a gas-like process whose tau falls as phi grows.
PHI_MIN_RELAX = 0.62
rl = sorted(table("relax"), key=lambda r: r["phi"])
rl = [r for r in rl if r["phi"] >= PHI_MIN_RELAX - 1e-9]


def pooled(rs, q):
    """The realisations of each density: (phi, n, mean q, its error), the error of the mean
    from their scatter for n >= 2, else the run's own error (as `spherojam relaxation`)."""
    out_ = []
    for phi in sorted({r["phi"] for r in rs}):
        group = [r for r in rs if r["phi"] == phi]
        o = over_seeds(group, q)
        out_.append((phi, len(group), o[q], o[q + "_err"]))
    return out_


taus = pooled(rl, "tau")
for phi, n, t, e in taus:
    if abs(phi - 0.675) < 1e-9:
        how_tau = "one run: its slope error" if n == 1 else f"mean of {n} realisations, error of the mean"
        compare("6 relaxation", f"tau at phi = {phi} ({how_tau})", SEED["tau(0.675)"], (t, e))


def decay(run_dir):
    """The decay of one relaxation run, read from its time series (independently of the
    engine's summary): decades of p in the run's fit window (`fit_p_min < p < fit_p_max` of
    its run.toml, the default 1e-8 and 1e-4), the rms of ln p about its least-squares
    line there, and that line's R^2."""
    import tomllib
    with open(os.path.join(run_dir, "run.toml"), "rb") as f:
        cfg = tomllib.load(f)
    p_min, p_max = cfg.get("fit_p_min", 1e-8), cfg.get("fit_p_max", 1e-4)
    t, lp = [], []
    with open(os.path.join(run_dir, "timeseries.csv")) as f:
        rd = csv.reader(f)
        head = [h.split(" [")[0] for h in next(rd)]
        it, ig, ip = head.index("time"), head.index("shear_rate"), head.index("p")
        for row in rd:
            p = float(row[ip])
            if float(row[ig]) == 0.0 and p_min < p < p_max:
                t.append(float(row[it]))
                lp.append(math.log(p))
    if len(t) < 3:
        return 0.0, float("inf"), 0.0
    n = len(t)
    mt, ml = sum(t) / n, sum(lp) / n
    sxx = sum((x - mt) ** 2 for x in t)
    slope = sum((x - mt) * (y - ml) for x, y in zip(t, lp)) / sxx
    ss_res = sum((y - ml - slope * (x - mt)) ** 2 for x, y in zip(t, lp))
    ss_tot = sum((y - ml) ** 2 for y in lp)
    return (max(lp) - min(lp)) / math.log(10.0), math.sqrt(ss_res / n), 1.0 - ss_res / ss_tot


# "ln p linear in time over several decades" (full mode: the quick runs stop at t = 3000 and
# test only the trend of tau): at least 2 decades of p in the fit window, and
# one straight line explaining at least 98% of the variance of ln p over all of them (near
# p ~ 1e-8 the decay is punctuated by rearrangements that kick p up by a factor ~2, which
# dominate the rms, so the rms is reported but not thresholded).
def seed_of(r):
    """`, seed K` where several runs share the density of `r`."""
    return f", seed {int(r['seed'])}" if sum(1 for q in rl if q["phi"] == r["phi"]) > 1 else ""


for r in rl if not quick else []:
    try:
        # The run directory is relative to the repository root, where run.sh runs this.
        dec, rms, r2 = derive(f"decay {r['dir']}", lambda: decay(r["dir"]))
    except OSError as e:
        add("6 relaxation", f"ln p linear at phi = {r['phi']}{seed_of(r)}", ">= 2 decades, R^2 >= 0.98", f"unreadable: {e}", False)
        continue
    add("6 relaxation", f"ln p linear at phi = {r['phi']}{seed_of(r)}", ">= 2 decades, R^2 >= 0.98", f"{dec:.2f} decades, R^2 {r2:.4f}, rms {rms:.3f}", dec >= 2.0 and r2 >= 0.98)
rp = os.path.join(out, "relaxation.json")
# With one run per density, a tau's error is its decay's slope error, which ignores the scatter
# between runs: the fit's errors are then scaled by sqrt(chi2/dof). Pooled realisations carry
# the scatter in their errors, unscaled.
single = any(n == 1 for _, n, _, _ in taus)
scaled = " (errors x sqrt(chi2/dof))" if single else ""


def error_scale(fit):
    """The factor on a relaxation fit's errors: sqrt(chi2/dof) (at least 1) with single runs."""
    return math.sqrt(max(fit["stats"]["chi2_per_dof"], 1.0)) if single else 1.0


if os.path.exists(rp):
    with open(rp) as f:
        r = json.load(f)
    s6 = error_scale(r)
    compare("6 relaxation", f"tau fit phi_J{scaled}", SEED["phi_J relax(1.2)"], (r["phi_J"]["value"], s6 * r["phi_J"]["error"]))
    compare("6 relaxation", f"tau fit beta, phi_J free{scaled}", SEED["beta relax(1.2)"], (r["beta"]["value"], s6 * r["beta"]["error"]))
elif not quick or len(taus) > 3:
    add("6 relaxation", "fit tau = A (phi_J - phi)^-beta", "converged", "fit failed", False)
# As the seed fitted it: beta with phi_J held at its graphical 0.705 (full mode).
rh = os.path.join(out, "relaxation-held.json")
if os.path.exists(rh):
    with open(rh) as f:
        r = json.load(f)
    s6 = error_scale(r)
    compare("6 relaxation", f"tau fit beta, phi_J held at 0.705{scaled}", SEED["beta relax(1.2)"], (r["beta"]["value"], s6 * r["beta"]["error"]))
elif os.path.exists(os.path.join(out, "relaxation-held.failed")):
    add("6 relaxation", "fit tau = A (0.705 - phi)^-beta", "converged", "fit failed", False)

# 7. Elastic dominance.
pmin, gmax = (0.64, 3e-3) if quick else (0.59, 1e-4)
dense = [r for r in sc if pmin <= r["phi"] <= 0.74 and r["shear_rate"] <= gmax]
if dense:
    worst = max(dense, key=lambda r: abs(r["p_el_over_p"] - 1))
    compare("7 elastic dominance", f"p_el / p farthest from 1 for {pmin} <= phi <= 0.74, gamma_dot <= {gmax} (phi = {worst['phi']}, alpha = {worst['alpha']})", SEED["p_el/p"], (worst["p_el_over_p"], worst["p_el_over_p_err"]))

# 8. Backend invariance.
def summary(d):
    def read():
        with open(os.path.join(out, d, "summary.json")) as f:
            s = json.load(f)["steady_state"]
        return {q: s[q]["mean"] for q in ["p", "z"]} | {q + "_err": s[q]["error"] for q in ["p", "z"]}
    return derive(f"summary {d}", read)


try:
    s1, s2 = summary("backend-serial"), summary("backend-rayon")
    for q in ["p", "z"]:
        # Bit-identical backends: the same number, not just within errors.
        gating("8 backends", f"{q}: serial vs rayon", f"{s1[q]!r} (serial)", f"{s2[q]!r}", s1[q] == s2[q])
except FileNotFoundError as e:
    gating("8 backends", "serial vs rayon", "both runs", f"missing: {e}", False)

# Report.
# commands.tsv accumulates over invocations (a rerun resumes the sweeps): the time of a step
# is the sum over invocations, listed in the order steps first appeared.
# A fourth column names the commit the binary was built from (rows of runs before run.sh
# recorded it carry what was written in by hand, or nothing). A sweep's time is the sum over
# invocations (each resumes where the last stopped); every other step reruns in full each
# time, so its time is that of its latest invocation.
SWEEPS = {"sphere", "rheology", "scaling", "scaling-wide", "relax"}
cmds = []
with open(os.path.join(out, "commands.tsv")) as f:
    for line in f:
        parts = line.rstrip("\n").split("\t")
        name, secs, cmd = parts[0], parts[1], parts[2]
        commit = parts[3] if len(parts) > 3 else ""
        # The commits that did the work: for a sweep those of invocations that ran points
        # (not the ones that found it finished), otherwise the latest.
        worked = name not in SWEEPS or float(secs) >= 1.0
        for k, (n0, s0, c0, m0) in enumerate(cmds):
            if (n0, c0) == (name, cmd):
                if name in SWEEPS:
                    add_c = worked and commit and commit not in m0.split(", ")
                    cmds[k] = (n0, s0 + float(secs), c0, f"{m0}, {commit}" if add_c and m0 else (commit if add_c else m0))
                else:
                    cmds[k] = (n0, float(secs), c0, commit)
                break
        else:
            cmds.append((name, float(secs), cmd, commit if worked else ""))
total = sum(c[1] for c in cmds)


def machine():
    try:
        with open("/proc/cpuinfo") as f:
            model = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        model = "an unknown CPU"
    return f"{os.cpu_count()} cores of {model}"


# Every invocation of run.sh runs the exact checks first: their rows count the invocations.
with open(os.path.join(out, "commands.tsv")) as f:
    rows_tsv = [l.rstrip("\n").split("\t") for l in f if l.strip()]
invocations = sum(1 for r in rows_tsv if r[0] == "exact")
# Rows up to the first stage rerun alone (`run.sh --stage`) are those of the whole suite.
first_stage = next((k for k, r in enumerate(rows_tsv) if r[0].startswith("stage-")), len(rows_tsv))
commits = sorted({r[3] for r in rows_tsv[:first_stage] if len(r) > 3 and r[3]})
if invocations == 1:
    how = f"in one invocation of run.sh from an empty `validation/out/{mode}/`"
else:
    how = f"over {invocations} invocations of run.sh (each resumed the sweeps)"
how += f", binary built from commit {', '.join(commits) or 'unknown'}"
# Stages rerun alone later (`run.sh --stage NAME`), each with its commit and machine (the
# machine of the whole suite is the one saved with its tables).
for k, r in enumerate(rows_tsv):
    if r[0].startswith("stage-"):
        on = derive(f"machine {r[0]}", machine)
        # The commits of the rows that did the stage's work (a sweep row that found its points
        # done did none).
        nxt = next((j for j in range(k + 1, len(rows_tsv)) if rows_tsv[j][0].startswith("stage-")), len(rows_tsv))
        sc = sorted({q[3] for q in rows_tsv[k:nxt] if len(q) > 3 and q[3] and (q[0] not in SWEEPS or float(q[1]) >= 1.0)})
        how += f"; stage {r[0][6:]} rerun alone (`{r[2]}`, commit {', '.join(sc) or 'unknown'}, on {on})"
suite_machine = saved["machine"] if first_stage < len(rows_tsv) and "machine" in saved else derive("machine", machine)
derived["machine"] = suite_machine
failed = [r for r in rows if not r[5]]
failed_gating = [r for r in failed if r[6]]
lines = [
    f"# spherojam validation report ({mode})",
    "",
    f"Run with `validation/run.sh{' --quick' if quick else ''}`; {len(rows)} checks, {len(failed)} failed "
    f"({len(failed_gating)} of the {sum(1 for r in rows if r[6])} engine checks, {len(failed) - len(failed_gating)} of the "
    f"{sum(1 for r in rows if not r[6])} physics comparisons); total wall time {total:.0f} s ({total / 60:.0f} min) on {suite_machine}, {how}.",
    "",
    f"Each comparison passes when the measured value lies within {K:g} combined standard errors of the expected one",
    "(the column `distance`); engine checks (`engine`) test exact theory or exact invariances and fail the suite;",
    "physics comparisons (`physics`: the seed's numbers, validation/seed-figures.md, or the exponents of the",
    "Bagnold and Newtonian regimes) are reported whether they pass or fail.",
    "Parameters of every run are in the sweep specs and run directories under "
    f"`validation/out/{mode}/` (each run's `run.toml`); the tables this report is computed from are committed in "
    f"`validation/tables-{mode}/`, and `python3 validation/report.py {mode} validation/tables-{mode}` rebuilds it from them.",
    "",
    "| check | quantity | expected (source) | measured | distance | kind | result |",
    "| --- | --- | --- | --- | --- | --- | --- |",
]
for c, q, e, m, d, p, g in rows:
    dist = "" if d is None else f"{d:.1f}"
    lines.append(f"| {c} | {q} | {e} | {m} | {dist} | {'engine' if g else 'physics'} | {'pass' if p else '**FAIL**'} |")
# What a failing comparison has taught us so far (shown under the table when it fails).
LEARNED = {
    "Newtonian exponent": "at the quick suite's rates (1e-3..4e-3) phi = 0.62 is shear thinning (exponent below 1): "
    "the Newtonian window of the seed (eta_p flat for 5e-6..1e-4 at phi = 0.60) lies at lower rates."
    if quick else "over the half decade 5e-5..1e-4 the exponent at phi = 0.62 carries an error of 0.2 at N = 64 and comes "
    "out below 1 (shear thinning); whether the Newtonian window starts below 5e-5 at this density is not yet tested.",
    "Bagnold exponent": "not yet understood; an untested hypothesis: near the contact onset the exponent falls below 2.",
    "O_0 peak position": "the quick rates are ten times the seed's 1e-4; whether the peak moves with the rate is not yet tested.",
    "tau fit phi_J": "the fitted divergence lies below the seed's graphical 0.705: our runs are smaller (N = 256 quick, "
    "1024 full, against 16384) and each density has one realisation, whose tau scatters by 1.6x between seeds.",
    "tau fit beta": "see phi_J: with phi_J lower, beta comes out lower.",
    "z at phi": "the engine's contact onset sits lower in phi than the seed's band at the seed's stated masses; with every mass "
    "1.4^3 lighter it comes within about one error of the band from phi = 0.56 (validation/conventions/README.md).",
    "B_p at phi": "at the seed's stated masses B_p is 2.5-3x the seed's; with every mass 1.4^3 lighter (the big particle's mass 1) "
    "B_p(0.52) is 9.4 +- 1.3 against 12.5 +- 1.5, eight seeds (validation/conventions/README.md): an unstated unit of mass in the seed.",
    "p_el / p": "p_el / p exceeds 1 by a few tenths of a percent (the dissipative pressure is negative)"
    + (" at the quick rates (up to 3e-3)." if quick else ", also at the seed's rates: 1.003-1.005 at phi = 0.60 for every "
       "rate from 2.5e-5 to 1e-4 and both axis conventions in validation/conventions; the seed's 'within 0.1 %' is a "
       "reading of its figure 3, so the gap may be the reading's. The excess grows with the asphericity and falls "
       "above jamming (this suite's scaling table at 1e-4, phi = 0.60: spheres 0.99997, alpha = 1.1 1.0002, alpha = 1.3 "
       "1.0037; alpha = 1.3 from 1.0037 at 0.60 to 1.0001 at 0.74). It does not grow with the contact damping: "
       "+0.0029, +0.0041, +0.0035 (errors 0.0005-0.0007) at k_d = 0.25, 0.5, 1.0, four seeds each, while spheres stay "
       "at or below 1 (validation/conventions/README.md); so it belongs to the shape, and the reason first offered (a "
       "contact's dissipative virial growing in proportion to k_d for ellipsoids) is refuted; not yet understood."),
    "collapse": "the collapse over one decade of rates does not pin phi_J for prolates (refits with other orders move it by 0.03).",
}
notes = []
for c, q, e, m, d, ok, g in rows:
    if not ok:
        why = next((v for k, v in LEARNED.items() if k in q or k in c), None)
        if why and why not in notes:
            notes.append(why)
if notes:
    lines += ["", "What the failing comparisons taught us:", ""] + [f"* {n}" for n in notes]
lines += ["", "## Commands and timings", "",
          "Seconds of wall time on this machine: for a sweep the sum over the invocations of `run.sh` that built",
          "`validation/out/` (a rerun resumes it where it stopped), for every other step its latest invocation",
          "(those rerun in full). `commit` is the commit the binary was built from, for each invocation that ran the step.", "",
          "| step | seconds | commit | command |", "| --- | --- | --- | --- |"]
for name, secs, cmd, commit in cmds:
    lines.append(f"| {name} | {secs:.1f} | {commit} | `{cmd}` |")
lines += ["", "## Plots", ""]
import shutil
plots = os.path.join(HERE, f"plots-{mode}")
os.makedirs(plots, exist_ok=True)
for png in sorted(p for p in os.listdir(plots if rebuild else out) if p.endswith(".png")):
    if not rebuild:
        shutil.copy(os.path.join(out, png), os.path.join(plots, png))
    lines.append(f"![{png}](plots-{mode}/{png})")
if quick:
    lines += ["", "Quick mode uses shear rates 10-100 times higher and strains 5-10 times shorter than",
              "the seed, so its physics checks test trends (z rising, the flow exponent falling from",
              "Bagnold towards Newtonian, flow alignment, tau growing with phi) rather than the seed's",
              "values; the full suite runs the seed's protocols (see run.sh for the reductions)."]
if not quick:
    # Comparison with the seed's numbers, in words (numbers filled in from this run).
    def load(name):
        path = os.path.join(out, name)
        if not os.path.exists(path):
            return None
        with open(path) as f:
            return json.load(f)

    def apart(v, e, ref):
        return abs(v - ref) / max(e, 1e-12)

    lines += ["", "## Comparison with the seed", ""]
    c1, c13, rx = load("collapse-1.0.json"), load("collapse-1.3.json"), load("relaxation.json")
    def versus(v, key):
        e, ee, _ = SEED[key]
        return f"against the seed's {e:g} ± {ee:g} ({abs(v['value'] - e) / math.hypot(v['error'], ee):.1f} combined errors)"

    for fit, label, a in ((c1, "Spheres", "1.0"), (c13, "Prolate alpha = 1.3", "1.3")):
        if fit:
            pj, b = fit["phi_J"], fit["beta"]
            lines.append(f"* **{label}** (collapse, N = 64, gamma_dot = 1e-4..1e-3): phi_J = "
                         f"{pj['value']:.4f} ± {pj['error']:.4f} {versus(pj, f'phi_J({a})')}, beta = {b['value']:.2f} ± "
                         f"{b['error']:.2f} {versus(b, f'beta({a})')}, chi2/dof {fit['stats']['chi2_per_dof']:.2f}.")
    if c13:
        lines.append("  One decade of rates pins phi_J for prolates less well than for spheres: the table of an earlier run "
                     "of this suite, refitted by hand (2026-12-13) with polynomial orders 3 to 5, gave phi_J 0.738 to 0.767 at "
                     "alpha = 1.3, while for spheres the same refits stayed within 0.637 to 0.645; the seed's protocol (rates "
                     "1e-5..1e-4, order 5, |X| < 0.4) is run in validation/seed-protocol/.")
    if rx and rl:
        pj, b, st = rx["phi_J"], rx["beta"], rx["stats"]
        scale = error_scale(rx)
        ej, eb = pj["error"] * scale, b["error"] * scale
        ns = sorted({int(r["n"]) for r in rl})
        rates = sorted({r["shear_rate"] for r in rl})
        with open(os.path.join(out, "relax.toml")) as f:
            spec_lines = f.read().splitlines()
        strain = next((l.split("=")[1].strip() for l in spec_lines if l.startswith("strain")), "?")
        floor = next((l.split("=")[1].strip() for l in spec_lines if l.startswith("fit_p_min")), "1e-8")
        phis = [r["phi"] for r in rl]
        reals = sorted({n for _, n, _, _ in taus})
        rule = f"tau > {rx['tau_min']:g}" if rx.get("tau_min") else f"phi >= {PHI_MIN_RELAX}"
        held = load("relaxation-held.json")
        lines.append(f"* **Relaxation, alpha = 1.2** (N = {', '.join(map(str, ns))}, pre-shear at {', '.join(f'{g:g}' for g in rates)} "
                     f"to strain {strain}, {min(phis)} <= phi <= {max(phis)}, {'/'.join(map(str, reals))} realisation(s) per density, "
                     f"tau from ln p over {floor} < p < 1e-4, densities fitted: {rule}): phi_J = {pj['value']:.4f} ± {ej:.2g}, "
                     f"beta = {b['value']:.2f} ± {eb:.2g}, chi2/dof {st['chi2_per_dof']:.3g} ({st['dof']} dof)"
                     + (", errors scaled by sqrt(chi2/dof) since one run's slope error ignores the scatter between runs" if single and scale > 1 else "")
                     + f": {apart(pj['value'], math.hypot(ej, 0.002), 0.705):.1f} and {apart(b['value'], math.hypot(eb, 0.004), 4.16):.1f} "
                     "combined errors from the seed's graphical 0.705 and 4.16"
                     + (f"; with phi_J held at 0.705, as the seed fitted, beta = {held['beta']['value']:.2f} ± {held['beta']['error'] * error_scale(held):.2g} "
                        f"(chi2/dof {held['stats']['chi2_per_dof']:.3g})" if held else "")
                     + ". The seed relaxes N = 16384 and reads phi_J off a log-log plot; tau depends on the pre-shear rate (the seed's "
                     "section 1.1.3: it grows with it) and on the system size near phi_J.")
        if ej > 0.01:
            lines.append(f"  The free fit's phi_J carries an error of {ej:.2g}: {len(taus)} densities over "
                         f"{max(phis) - min(phis):.3g} in phi do not pin it, so its pass says little; the held fit is the seed's procedure.")
        tds = {phi: (m, e) for phi, _, m, e in pooled(rl, "tau_diss")}
        lines += ["", "  | phi | runs | tau | tau_diss = 2E/(sigma gamma_dot) | tau / tau_diss |", "  | --- | --- | --- | --- | --- |"]
        for phi, n, t, e in taus:
            d, de = tds[phi]
            lines.append(f"  | {phi} | {n} | {t:.4g} ± {e:.2g} | {d:.4g} ± {de:.2g} | {t / d:.2f} |")
        ratios = [t / tds[phi][0] for phi, _, t, _ in taus]
        lines += ["", f"  tau / tau_diss runs from {min(ratios):.2f} to {max(ratios):.2f}; the seed (section 1.1.3, after Olsson) expects "
                  "the two to behave the same near phi_J only as the pre-shear rate goes to 0."]
    lines += ["", "The seed's numbers and their errors are those of validation/seed-figures.md, so the distances are in",
              "combined errors. Below phi = 0.62 the relaxation is gas-like (tau falls as phi grows), so no relaxation fit starts below it."]
report = os.path.join(HERE, f"report{'-quick' if quick else ''}.md")
with open(report, "w") as f:
    f.write("\n".join(lines) + "\n")
if not rebuild:
    # The small files the report is computed from (no run directories), for a rebuild.
    os.makedirs(TABLES, exist_ok=True)
    for name in os.listdir(TABLES):
        os.remove(os.path.join(TABLES, name))
    for name in sorted(os.listdir(out)):
        if os.path.isfile(os.path.join(out, name)) and name.endswith((".csv", ".json", ".failed", ".toml", ".tsv")):
            shutil.copy(os.path.join(out, name), os.path.join(TABLES, name))
    with open(os.path.join(TABLES, "derived.json"), "w") as f:
        json.dump(derived, f, indent=1, sort_keys=True)
        f.write("\n")
print("\n".join(lines[:11 + len(rows)]))
print(f"wrote {os.path.normpath(report)}")
sys.exit(1 if failed_gating else 0)
