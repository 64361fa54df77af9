#!/usr/bin/env python3
"""Compares the convention experiments' contact numbers with the seed's z(phi) curves.

usage: compare.py DIR  (DIR holds prolate.csv, oblate-0.9.csv, oblate-0.8.csv and the other
tables from `spherojam collect`); prints Markdown tables. Each z is the mean over seeds, its error the
larger of the standard error over seeds and the mean block error; the seed's values are those of
validation/seed-figures.md section 3 (gamma_dot = 5e-5), with half their band (or the reading
error, 0.05) as error. Distances are in combined errors.
"""
import csv
import math
import os
import sys

SEED = {
    "band": {0.52: (0.10, 0.15), 0.56: (0.6, 0.75), 0.58: (2.7, 2.9), 0.59: (3.5, 4.1), 0.60: (4.35, 4.7)},
    0.9: {0.62: 0.56, 0.63: 1.0, 0.64: 2.15, 0.65: 3.2},
    0.8: {0.685: 0.3, 0.705: 0.8, 0.72: 2.1, 0.73: 3.3, 0.74: 4.0},
}
READING = 0.05


def rows(path):
    with open(path) as f:
        return [{k: (float(v) if k not in ("dir", "protocol", "dissipation", "dynamics") else v) for k, v in r.items()} for r in csv.DictReader(f)]


def mean_sem(v):
    """Mean and standard error of the mean (0 for a single value)."""
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v)) if len(v) > 1 else 0.0


def section(title, head, lines):
    """A Markdown table under a heading, or nothing without rows."""
    cols = head.count("|") - 1
    return [f"### {title}", "", head, "|" + " --- |" * cols] + lines + [""] if lines else []


def z_over_seeds(rs):
    m, sd = mean_sem([r["z"] for r in rs])
    blk = sum(r["z_err"] for r in rs) / len(rs)
    return m, max(sd, blk), len(rs)


def groups(rs):
    g = {}
    for r in rs:
        g.setdefault((r["alpha"], round(r["phi"], 4)), []).append(r)
    return g


def onset(curve, level=1.0):
    """Where a curve [(phi, (z, error))] sorted by phi first reaches z = level, interpolated
    linearly between the bracketing points, with the error propagated from their z errors;
    None if it never does."""
    for (p1, (z1, e1)), (p2, (z2, e2)) in zip(curve, curve[1:]):
        if z1 < level <= z2:
            t = (level - z1) / (z2 - z1)
            # d phi_C / d z1 = -(1 - t) dphi / dz, d phi_C / d z2 = -t dphi / dz.
            k = (p2 - p1) / (z2 - z1)
            return p1 + t * (p2 - p1), k * math.hypot((1 - t) * e1, t * e2)
    return None


def main():
    d = sys.argv[1]
    out = []
    def present(files):
        return [r for f in files if os.path.exists(os.path.join(d, f)) for r in rows(os.path.join(d, f))]

    for title, band in (("Spheres and prolates against the seed's band (1.0 <= alpha <= 1.3)",
                         present(("prolate.csv", "prolate-1.1-1.2.csv"))),
                        ("Spheres and prolates with the big particle's mass 1 (`mass-big1.toml`, dt = 0.03) against the seed's band",
                         present(("mass-big1.csv",)))):
        if not band:
            continue
        out += [f"### {title}", "",
                "| alpha | phi | z (this engine) | seed band | distance |", "| --- | --- | --- | --- | --- |"]
        for (a, phi), rs in sorted(groups(band).items()):
            m, e, n = z_over_seeds(rs)
            lo, hi = SEED["band"][phi]
            ref, ref_e = (lo + hi) / 2, (hi - lo) / 2
            dist = abs(m - ref) / math.hypot(e, ref_e)
            out.append(f"| {a:g} | {phi:g} | {m:.3f} ± {e:.3f} ({n} seeds) | {lo}-{hi} | {dist:.1f} |")
        out.append("")
    for a in (0.9, 0.8):
        p = os.path.join(d, f"oblate-{a}.csv")
        if not os.path.exists(p):
            continue
        seed = SEED[a]
        out += [f"### alpha = {a}: z at phi, against the seed's z at phi (same phi) and at phi / alpha (hypothesis)", "",
                "| phi | z (this engine) | seed z(phi) | distance | seed z(phi / alpha) | distance |",
                "| --- | --- | --- | --- | --- | --- |"]
        for (_, phi), rs in sorted(groups(rows(p)).items()):
            m, e, n = z_over_seeds(rs)

            def cell(x):
                ref = next((v for k, v in seed.items() if abs(k - x) < 1e-3), None)
                if ref is None:
                    return "", ""
                return f"{ref}", f"{abs(m - ref) / math.hypot(e, READING):.1f}"
            s1, d1 = cell(phi)
            s2, d2 = cell(phi / a)
            out.append(f"| {phi:g} | {m:.3f} ± {e:.3f} ({n} seeds) | {s1} | {d1} | {s2} | {d2} |")
        out.append("")
    for conv in ("volume", "long"):
        p = os.path.join(d, f"bagnold-{conv}.csv")
        if not os.path.exists(p):
            continue
        out += [f"### alpha = 1.3, {conv} semi-axes: B_p at phi = 0.52 and eta_p at 0.60 per rate and seed", "",
                "| phi | gamma_dot | seed | z | B_p | eta_p | p_el / p |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in sorted(rows(p), key=lambda r: (r["phi"], r["shear_rate"], r["seed"])):
            out.append(f"| {r['phi']:g} | {r['shear_rate']:g} | {int(r['seed'])} | {r['z']:.3f} | "
                       f"{r['B_p']:.3g} ± {r['B_p_err']:.2g} | {r['eta_p']:.3g} ± {r['eta_p_err']:.2g} | {r['p_el_over_p']:.3f} |")
        out.append("")
    # Eight seeds at the seed's rate: B_p at 0.52 and eta_p at 0.60 per convention.
    sets = [("volume axes", ["bagnold-volume.csv", "seeds-volume.csv"]),
            ("long axes, small mass 1/alpha^2", ["bagnold-long.csv", "seeds-long.csv"]),
            ("long axes, small mass 1", ["long-mass1.csv"]),
            ("volume axes, big mass 1 (small 1/1.4^3), dt = 0.03", ["mass-big1.csv"])]
    ref = {"B_p": (12.5, 1.5), "eta_p": (1.025, 0.065)}
    lines = []
    for label, files in sets:
        rs = [r for f in files if os.path.exists(os.path.join(d, f)) for r in rows(os.path.join(d, f))
              if abs(r["shear_rate"] - 5e-5) < 1e-12 and abs(r["alpha"] - 1.3) < 1e-9]
        for phi, q in ((0.52, "B_p"), (0.60, "eta_p")):
            v = sorted(r[q] for r in rs if abs(r["phi"] - phi) < 1e-9)
            if len(v) < 2:
                continue
            m, sem = mean_sem(v)
            e, ee = ref[q]
            lines.append(f"| {label} | {q} at {phi} | {len(v)} | {m:.3g} ± {sem:.2g} | {v[len(v) // 2]:.3g} | "
                         f"{e} ± {ee} | {abs(m - e) / math.hypot(sem, ee):.1f} |")
    out += section("alpha = 1.3 at gamma_dot = 5e-5, all seeds: mean (standard error over seeds) against the seed",
                   "| convention | quantity | seeds | mean | median | seed | distance |", lines)
    # The contact onset phi_C per aspect ratio (seed-figures 3), by one rule for the engine
    # and for the seed's curves.
    lines = []
    band = sorted((phi, ((lo + hi) / 2, (hi - lo) / 2)) for phi, (lo, hi) in SEED["band"].items())
    seed_c = {1.0: onset(band), 0.9: onset(sorted((k, (v, READING)) for k, v in SEED[0.9].items())),
              0.8: onset(sorted((k, (v, READING)) for k, v in SEED[0.8].items()))}
    stated = {1.0: 0.57, 0.9: 0.63, 0.8: 0.72}
    for files, alphas in ((("prolate.csv", "prolate-1.1-1.2.csv"), (1.0, 1.1, 1.2, 1.3)),
                          (("oblate-0.9.csv",), (0.9,)), (("oblate-0.8.csv",), (0.8,))):
        rs = present(files)
        for a in alphas:
            g = groups([r for r in rs if abs(r["alpha"] - a) < 1e-9])
            curve = sorted((phi, z_over_seeds(v)[:2]) for (_, phi), v in g.items())
            if not curve:
                continue
            c = onset(curve)
            if c is None:
                continue
            # Oblates in the seed's convention (phi / alpha, the experiment above).
            scale = 1.0 / a if a < 1.0 else 1.0
            ref = seed_c[1.0 if a >= 1.0 else a]
            dist = abs(c[0] * scale - ref[0]) / math.hypot(c[1] * scale, ref[1])
            conv = " (phi / alpha)" if a < 1.0 else ""
            lines.append(f"| {a:g} | {c[0] * scale:.4f} ± {c[1] * scale:.4f}{conv} | {ref[0]:.4f} ± {ref[1]:.4f} | "
                         f"{stated[1.0 if a >= 1.0 else a]} | {dist:.1f} |")
    out += section("Contact onset phi_C: where z(phi), interpolated linearly, first reaches 1 (gamma_dot = 5e-5)",
                   "| alpha | phi_C (this engine) | phi_C of the seed's curve (same rule) | the seed's stated phi_C | distance |",
                   lines)
    # The damping experiment (damping-KD.toml): p_el / p - 1 against k_d, mean over seeds.
    lines = []
    for kd in ("0.25", "0.5", "1.0"):
        f = os.path.join(d, f"damping-{kd}.csv")
        if not os.path.exists(f):
            continue
        rs = rows(f)
        for a in sorted({r["alpha"] for r in rs}):
            v = [r["p_el_over_p"] - 1 for r in rs if r["alpha"] == a]
            m, sem = mean_sem(v)
            lines.append(f"| {kd} | {a:g} | {len(v)} | {m:+.5f} ± {sem:.5f} | {max(v):+.5f} |")
    out += section("p_el / p - 1 against the contact damping k_d (phi = 0.60, gamma_dot = 1e-4, N = 64)",
                   "| k_d | alpha | seeds | p_el / p - 1 (standard error over seeds) | largest |", lines)
    print("\n".join(out))


if __name__ == "__main__":
    main()
