#!/usr/bin/env python3
"""The seed-protocol experiments against the seed's numbers (validation/seed-figures.md).

usage: compare.py DIR  (DIR holds collapse-NAME.json from `spherojam collapse`, or collapse-NAME.failed,
mapping-1.3.json from `spherojam mapping` and orientation-1.3.csv from `spherojam collect`); prints
Markdown tables.

Collapse (section 1): phi_J and beta of the fit against the seed's, with the fit's errors (refits
on data redrawn from their errors) and the seed's.

Orientation (section 4): O_k(phi) and the O_0 peak at alpha = 1.3, gamma_dot = 1e-4. Each O_k is the mean over seeds, its error the larger of the standard error over seeds and the mean
block error. The seed gives no error bars for O_k: its values carry the reading error of its figure,
0.002 (about 0.5 % of the axis span, rounded up); the peak's height and position carry the errors
of validation/report.py, 0.003 and 0.005. The peak is the vertex of the parabola through the three highest means
of O_0, its errors from redrawing those means from their errors (2000 draws, seed 1). A check
passes within K = 2 combined errors, the rule of report.py.
"""
import csv
import json
import math
import os
import random
import sys

SEED = {0.52: (0.373, 0.308, 0.319), 0.625: (0.531, 0.226, 0.243), 0.645: (0.529, 0.256, 0.215),
        0.705: (0.425, 0.318, 0.257), 0.765: (0.412, 0.322, 0.266)}
PEAK = (0.541, 0.640)
READ, K = 0.002, 2.0
# The peak's errors are those fixed in validation/report.py (SEED) before any of these runs.
PEAK_ERR, POS = 0.003, 0.005


def mean_err(rows, q):
    v = [r[q] for r in rows]
    m = sum(v) / len(v)
    sem = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v)) if len(v) > 1 else 0.0
    blk = sum(r[q + "_err"] for r in rows) / len(rows)
    return m, max(sem, blk)


def vertex(p):
    (x0, y0), (x1, y1), (x2, y2) = p
    d = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d
    c = (x1 * x2 * (x1 - x2) * y0 + x2 * x0 * (x2 - x0) * y1 + x0 * x1 * (x0 - x1) * y2) / d
    if a >= 0:
        return None
    xv = -b / (2 * a)
    return c - b * b / (4 * a), xv


def line(name, exp, eerr, got, gerr):
    d = abs(got - exp) / math.hypot(eerr, gerr)
    return f"| {name} | {exp:.4g} ± {eerr:.2g} | {got:.4g} ± {gerr:.2g} | {d:.1f} | {'pass' if d <= K else 'FAIL'} |"


# The seed's collapse results (seed-figures.md section 1): alpha -> (phi_J, error, beta, error).
COLLAPSE = {"1.0": (0.6370, 0.0017, 2.40, 0.30), "1.3": (0.7139, 0.0017, 3.89, 0.20)}
# The collapse fits, by file name: collapse-NAME.json (a fit) or collapse-NAME.failed (its error).
COLLAPSE_RUNS = ["1.0", "1.3", "1.3-dense"]


def collapse(path, a):
    c = json.load(open(path))
    pj, b, st = c["phi_J"], c["beta"], c["stats"]
    e = COLLAPSE[a]
    return ["| check | seed | this engine | distance | result |", "| --- | --- | --- | --- | --- |",
            line(f"phi_J, alpha = {a}", e[0], e[1], pj["value"], pj["error"]),
            line(f"beta, alpha = {a}", e[2], e[3], b["value"], b["error"]),
            "", f"chi2/dof {st['chi2_per_dof']:.2f}, {st['points']} points; {qh(c, a)}."]


# The seed's q and h, where it gives them (the figure label of alpha = 1.3, seed-figures.md 1).
QH = {"1.3": (0.20, 0.01, -0.20, 0.005)}


def qh(c, a):
    """The fit's q and h, against the seed's where it gives them (reported, not checked)."""
    q, h = c["q"], c["h"]
    text = f"q = {q['value']:.3f} ± {q['error']:.3f}, h = {h['value']:.3f} ± {h['error']:.3f}"
    if a in QH:
        sq, sqe, sh, she = QH[a]
        text += (f" (the seed's figure label: q = {sq} ± {sqe}, h = {sh} ± {she}; "
                 f"{abs(q['value'] - sq) / math.hypot(q['error'], sqe):.1f} and {abs(h['value'] - sh) / math.hypot(h['error'], she):.1f} combined errors)")
    else:
        text += " (the seed gives none)"
    return text


# The seed's mapping at alpha = 1.3 (seed-figures.md section 2): phi_J and beta with errors; c and
# w are the labels of its figure, chosen graphically, without errors (compared, not checked).
MAPPING = (0.71, 0.002, 4.0, 0.2, 1.9, 0.48)


def mapping(path):
    m = json.load(open(path))
    e, st = MAPPING, m["stats"]
    est = lambda k: f"{m[k]['value']:.4g} ± {m[k]['error']:.2g}"
    return ["| check | seed | this engine | distance | result |", "| --- | --- | --- | --- | --- |",
            line("phi_J, alpha = 1.3", e[0], e[1], m["phi_J"]["value"], m["phi_J"]["error"]),
            line("beta, alpha = 1.3", e[2], e[3], m["beta"]["value"], m["beta"]["error"]),
            f"| c (no error given) | {e[4]} | {est('c')} | | not a check |",
            f"| w (no error given) | {e[5]} | {est('w')} | | not a check |",
            "", f"A = {est('A')}; chi2/dof {st['chi2_per_dof']:.2f}, {st['points']} points."]


def read_rows(path):
    return [{k: (float(v) if k not in ("dir", "protocol", "dissipation", "dynamics") else v)
             for k, v in r.items()} for r in csv.DictReader(open(path))]


def peak(o0, height, herr, pos, perr):
    """Checks of the O_0 peak: the vertex of the parabola through the three highest means."""
    top = sorted(sorted(o0, key=lambda p: -o0[p][0])[:3])
    best = vertex([(p, o0[p][0]) for p in top])
    if not best:
        return [f"| O_0 peak | {height:.3g} at {pos:g} | no maximum among phi = {', '.join(f'{p:g}' for p in top)} | | FAIL |"]
    rng = random.Random(1)
    draws = [vertex([(p, o0[p][0] + o0[p][1] * rng.gauss(0, 1)) for p in top]) for _ in range(2000)]
    draws = [d for d in draws if d and top[0] <= d[1] <= top[-1]]
    sd = lambda v: math.sqrt(sum((x - sum(v) / len(v)) ** 2 for x in v) / (len(v) - 1))
    return [line("O_0 peak height", height, herr, best[0], sd([d[0] for d in draws])),
            line("O_0 peak position phi", pos, perr, best[1], sd([d[1] for d in draws])),
            f"\nParabola through phi = {', '.join(f'{p:g}' for p in top)}; {len(draws)} of 2000 redraws kept a maximum inside them."]


def by_phi(rows):
    by = {}
    for r in rows:
        by.setdefault(round(r["phi"], 6), []).append(r)
    return by


def o_table(by):
    """O_k, z, S2 (largest eigenvalue of the sample-averaged order tensor: its finite-N floor
    is the spheres' S2 at the same N, not the seed's one-snapshot floor) and the rotation
    rate -<omega_z> / gamma_dot, each the mean over seeds."""
    out = ["| phi | seeds | O_0 | O_1 | O_2 | z | S2 | -<omega_z>/gamma_dot |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for phi in sorted(by):
        cells = [mean_err(by[phi], q) for q in ("o_flow", "o_gradient", "o_vorticity", "z", "S2", "rotation_rate")]
        out.append(f"| {phi:g} | {len(by[phi])} | " + " | ".join(f"{m:.3f} ± {e:.3f}" for m, e in cells) + " |")
    return out


def orientation(path):
    by = by_phi(read_rows(path))
    o0 = {phi: mean_err(by[phi], "o_flow") for phi in by}
    checks = ["| check | seed | this engine | distance | result |", "| --- | --- | --- | --- | --- |"]
    for phi, vals in SEED.items():
        if phi not in by:
            continue
        for k, q in enumerate(("o_flow", "o_gradient", "o_vorticity")):
            m, e = mean_err(by[phi], q)
            checks.append(line(f"O_{k} at phi = {phi:g}", vals[k], READ, m, e))
    checks += peak(o0, PEAK[0], PEAK_ERR, PEAK[1], POS)
    return o_table(by) + [""] + checks


# The seed on the other aspect ratios (section 4): spheres 1/3 "within noise"; prolate peak
# height O_0 / alpha ~ 0.41 (read as 0.41 +- 0.005) at a nearly alpha-independent position
# (the alpha = 1.3 position and error). Fixed in orientation-prolates.toml before running.
RATIO, RATIO_ERR = 0.41, 0.005


def orientation_prolates(path):
    rows = read_rows(path)
    out = []
    for a in sorted({r["alpha"] for r in rows}):
        by = by_phi([r for r in rows if r["alpha"] == a])
        out += [f"#### alpha = {a:g}", ""] + o_table(by) + [""]
        checks = ["| check | seed | this engine | distance | result |", "| --- | --- | --- | --- | --- |"]
        if a == 1.0:
            far = 0
            for phi in sorted(by):
                # Diagnostic (not the check fixed before running): the quenched sampling error
                # of N isotropic axes, sqrt(4/45 / (N seeds)), the floor report.py applies.
                floor = math.sqrt(4 / 45 / sum(r["n"] for r in by[phi]))
                for k, q in enumerate(("o_flow", "o_gradient", "o_vorticity")):
                    m, e = mean_err(by[phi], q)
                    checks.append(line(f"O_{k} at phi = {phi:g}", 1 / 3, 0.0, m, e))
                    far += abs(m - 1 / 3) > K * math.hypot(e, floor)
            checks.append(f"\nDiagnostic: with the sampling error of N isotropic axes, sqrt(4/45/(N seeds)) = {floor:.3f}, combined, {far} of {3 * len(by)} lie beyond {K:g} errors.")
        else:
            o0 = {phi: mean_err(by[phi], "o_flow") for phi in by}
            checks += peak(o0, RATIO * a, RATIO_ERR * a, PEAK[1], POS)
            top = max(o0, key=lambda p: o0[p][0])
            checks.append(f"\nDiagnostic: the largest mean O_0 is {o0[top][0]:.3f} ± {o0[top][1]:.3f} at phi = {top:g}; O_0 / alpha there {o0[top][0] / a:.3f}.")
        out += checks + [""]
    return out


def main():
    d = sys.argv[1]
    out = []
    for name in COLLAPSE_RUNS:
        a = name.split("-")[0]
        extra = ", with the dense follow-up (collapse-1.3-dense-a/b.toml)" if name != a else ""
        title = [f"### Collapse of p, alpha = {a}{extra} (seed-figures.md section 1)", ""]
        if os.path.exists(os.path.join(d, f"collapse-{name}.json")):
            out += title + collapse(os.path.join(d, f"collapse-{name}.json"), a) + [""]
        elif os.path.exists(os.path.join(d, f"collapse-{name}.failed")):
            e = COLLAPSE[a]
            msg = open(os.path.join(d, f"collapse-{name}.failed")).read().strip()
            out += title + ["| check | seed | this engine | distance | result |", "| --- | --- | --- | --- | --- |",
                            f"| phi_J and beta, alpha = {a} | {e[0]} ± {e[1]}, {e[2]} ± {e[3]} | no fit: {msg} | | FAIL |", ""]
        diag = os.path.join(d, f"collapse-{name}-nowindow.json")
        if os.path.exists(diag):
            c = json.load(open(diag))
            pj, b, st = c["phi_J"], c["beta"], c["stats"]
            e = COLLAPSE[a]
            dj = abs(pj["value"] - e[0]) / math.hypot(pj["error"], e[1])
            db = abs(b["value"] - e[2]) / math.hypot(b["error"], e[3])
            out += [f"Diagnostic (not the seed's protocol: the same fit without the |X| window, collapse-{name}-nowindow.args): "
                    f"phi_J = {pj['value']:.4f} ± {pj['error']:.4f}, beta = {b['value']:.2f} ± {b['error']:.2f} "
                    f"({dj:.1f} and {db:.1f} combined errors from the seed's), chi2/dof {st['chi2_per_dof']:.2f}, {st['points']} points; {qh(c, a)}.", ""]
    if os.path.exists(os.path.join(d, "mapping-1.3.json")):
        out += ["### Soft-to-hard mapping, alpha = 1.3 (seed-figures.md section 2)", ""] + mapping(os.path.join(d, "mapping-1.3.json")) + [""]
    if os.path.exists(os.path.join(d, "orientation-1.3.csv")):
        out += ["### Orientation, alpha = 1.3, gamma_dot = 1e-4 (seed-figures.md section 4)", ""] + orientation(os.path.join(d, "orientation-1.3.csv")) + [""]
    if os.path.exists(os.path.join(d, "orientation-prolates.csv")):
        out += ["### Orientation, alpha = 1.0, 1.1, 1.2, gamma_dot = 1e-4 (seed-figures.md section 4)", ""] + orientation_prolates(os.path.join(d, "orientation-prolates.csv"))
    print("\n".join(out))


if __name__ == "__main__":
    main()
