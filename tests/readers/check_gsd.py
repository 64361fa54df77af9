#!/usr/bin/env python3
"""Reads the last frame of a spherojam GSD trajectory with the `gsd` package (HOOMD schema),
freud and OVITO, and checks it against the run's own values.

usage: check_gsd.py trajectory.gsd EXPECTED.json

EXPECTED.json as for check_xyz.py, plus `lengths` (L_x, L_y, L_z), `offset` (Lees-Edwards),
`step`, `strain` and `s2` (the run's nematic order of the frame, which freud's must match). The schema's chunks are single precision (tolerance 1e-6 relative);
spherojam's log chunks are double. Positions must lie in HOOMD's tilted, centred cell and be
an image of the run's (shifted by a multiple of L_x along x). Readers that are not installed
are skipped, unless SPHEROJAM_REQUIRE_READERS=1 (CI), where that fails.
"""
import sys

import numpy as np

from check_xyz import close, run_checks


def positions_are_images(what, got, ex):
    lx, ly, lz = ex["lengths"]
    want = np.asarray(ex["pos"]) - 0.5 * np.array([lx, ly, lz])
    d = np.asarray(got, dtype=float) - want
    close(what + " y, z", d[:, 1:], np.zeros_like(d[:, 1:]), tol=1e-6 * max(lx, ly, lz))
    k = d[:, 0] / lx
    close(what + " x images", k, np.round(k), tol=1e-6)
    xy = ex["offset"] / ly
    s = np.asarray(got)[:, 0] - xy * np.asarray(got)[:, 1]
    if not np.all((s >= -0.5 * lx - 1e-5) & (s < 0.5 * lx + 1e-5)):
        raise AssertionError(what + ": a particle outside HOOMD's cell")


def check_gsd(path, ex):
    import gsd.hoomd
    import gsd.version

    with gsd.hoomd.open(path) as t:
        f = t[len(t) - 1]
    lx, ly, lz = ex["lengths"]
    box = f.configuration.box
    close("gsd box", box, [lx, ly, lz, ex["offset"] / ly, 0, 0], tol=1e-6)
    if int(f.configuration.step) != ex["step"]:
        raise AssertionError(f"gsd step {f.configuration.step}, expected {ex['step']}")
    close("gsd strain", f.log["spherojam/strain"], [ex["strain"]])
    if list(f.particles.types) != ["small", "big"]:
        raise AssertionError(f"gsd types {f.particles.types}")
    names = [f.particles.types[k] for k in f.particles.typeid]
    if names != ex["species"]:
        raise AssertionError("gsd typeid differs from the species")
    positions_are_images("gsd positions", f.particles.position, ex)
    q = np.asarray(ex["quat"])
    close("gsd orientation", f.particles.orientation, q[:, [3, 0, 1, 2]], tol=1e-6)
    close("gsd velocity", f.particles.velocity, ex["vel"], tol=1e-6)
    close("gsd mass", f.particles.mass, ex["mass"], tol=1e-6)
    close("gsd angular velocity", f.log["particles/angular_velocity"], ex["omega"])
    if "force" in ex:
        close("gsd force", f.log["particles/force"], ex["force"])
        close("gsd torque", f.log["particles/torque"], ex["torque"])
        nc = int(f.log["contacts/N"][0])
        if nc != ex["contacts"]:
            raise AssertionError(f"gsd contacts/N {nc}, expected {ex['contacts']}")
        for name, cols in [("pair", 2), ("point", 3), ("normal", 3), ("force", 3), ("mu", 1)]:
            a = np.asarray(f.log["contacts/" + name]).reshape(nc, -1)
            if a.shape[1] != cols:
                raise AssertionError(f"gsd contacts/{name} shape {a.shape}")
        close("gsd contact normals", np.linalg.norm(f.log["contacts/normal"], axis=1), np.ones(nc))
    for k, shape in enumerate(f.particles.type_shapes):
        want = ex["shape"][ex["species"].index(f.particles.types[k])]
        close(f"gsd shape {k}", [shape["a"], shape["b"], shape["c"]], want)
        if shape["type"] != "Ellipsoid":
            raise AssertionError(f"gsd type_shapes {shape}")
    return f"gsd {gsd.version.version}"


def check_freud(path, ex):
    import freud
    import gsd.hoomd

    with gsd.hoomd.open(path) as t:
        f = t[len(t) - 1]
    q = np.asarray(f.particles.orientation, dtype=float)
    w, x, y, z = q.T
    # The body x axis (the spheroid's symmetry axis) in the world frame.
    u = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    nematic = freud.order.Nematic()
    nematic.compute(u)
    close("freud nematic order vs s2", [nematic.order], [ex["s2"]], tol=1e-5)
    return f"freud {freud.__version__}"


def check_ovito(path, ex):
    import ovito
    from ovito.io import import_file

    pipeline = import_file(path)
    data = pipeline.compute(pipeline.source.num_frames - 1)
    p = data.particles
    cell = np.asarray(data.cell[...])
    lx, ly, lz = ex["lengths"]
    close("ovito cell", cell[:, :3].T, [[lx, 0, 0], [ex["offset"], ly, 0], [0, 0, lz]], tol=1e-6)
    positions_are_images("ovito positions", p.positions[...], ex)
    close("ovito velocity", p["Velocity"][...], ex["vel"], tol=1e-6)
    q = np.asarray(ex["quat"])
    close("ovito orientation", p["Orientation"][...], q, tol=1e-6)
    types = p.particle_types
    names = [types.type_by_id(t).name for t in types[...]]
    if names != ex["species"]:
        raise AssertionError("ovito particle types differ from the species")
    return f"ovito {'.'.join(map(str, ovito.version))}"


if __name__ == "__main__":
    sys.exit(run_checks([("gsd", check_gsd), ("freud", check_freud), ("ovito", check_ovito)]))
