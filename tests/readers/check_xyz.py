#!/usr/bin/env python3
"""Reads a spherojam extended XYZ frame with the readers users have (ASE, OVITO) and checks
what each reports against the run's own values.

usage: check_xyz.py FRAME.xyz EXPECTED.json

EXPECTED.json (written by the test `snapshots_read_right_in_ase_ovito_and_gsd`): `cell` (3 x 3,
rows a1, a2, a3), and per particle `species`, `pos`, `vel`, `omega`, `quat` (x y z w), `mass`.
Each reader that is not installed is reported as skipped, unless SPHEROJAM_REQUIRE_READERS=1
(CI, which installs them), where that fails. Exit status 0 when every check passed.
"""
import json
import os
import sys

import numpy as np


def close(what, got, want, tol=1e-12):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    if got.shape != want.shape:
        raise AssertionError(f"{what}: shape {got.shape}, expected {want.shape}")
    scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
    err = float(np.max(np.abs(got - want))) if want.size else 0.0
    if not err <= tol * scale:
        raise AssertionError(f"{what}: off by {err:.3e}")


def check_ase(path, ex):
    import ase
    import ase.io

    a = ase.io.read(path, index=-1)
    close("ase cell", a.cell[:], ex["cell"])
    close("ase positions", a.get_positions(), ex["pos"])
    close("ase masses", a.get_masses(), ex["mass"])
    close("ase velocities", a.get_velocities(), ex["vel"])
    # Every particle the dummy element X: no chemical element guessed from a name.
    symbols = set(a.get_chemical_symbols())
    if symbols != {"X"}:
        raise AssertionError(f"ase symbols {symbols}, expected {{'X'}}")
    return f"ase {ase.__version__}"


def check_ovito(path, ex):
    import ovito
    from ovito.io import import_file

    pipeline = import_file(path)
    data = pipeline.compute(pipeline.source.num_frames - 1)
    p = data.particles
    close("ovito cell", np.asarray(data.cell[...])[:, :3].T, ex["cell"])
    close("ovito positions", p.positions[...], ex["pos"])
    close("ovito velocity", p["Velocity"][...], ex["vel"])
    close("ovito angular velocity", p["Angular Velocity"][...], ex["omega"])
    if "force" in ex:
        close("ovito force", p["Force"][...], ex["force"])
        close("ovito torque", p["Torque"][...], ex["torque"])
    # OVITO stores orientations and shapes in single precision.
    close("ovito orientation", p["Orientation"][...], ex["quat"], tol=1e-7)
    types = p.particle_types
    names = [types.type_by_id(t).name for t in types[...]]
    if names != ex["species"]:
        raise AssertionError("ovito particle types differ from the species")
    close("ovito shapes", p["Aspherical Shape"][...], ex["shape"], tol=1e-7)
    return f"ovito {'.'.join(map(str, ovito.version))}"


def run_checks(checks):
    """Runs `checks` ((module, function) pairs) on argv's file and expected values; a reader
    that is not installed is skipped, unless SPHEROJAM_REQUIRE_READERS=1. Exit status."""
    path, expected = sys.argv[1], sys.argv[2]
    with open(expected) as f:
        ex = json.load(f)
    require = os.environ.get("SPHEROJAM_REQUIRE_READERS") == "1"
    checked, skipped = [], []
    for name, check in checks:
        try:
            __import__(name)
        except ImportError:
            if require:
                print(f"error: {name} is not installed and SPHEROJAM_REQUIRE_READERS=1")
                return 1
            skipped.append(name)
            continue
        checked.append(check(path, ex))
    print("checked:", ", ".join(checked) or "none", "| skipped (not installed):",
          ", ".join(skipped) or "none")
    return 0


if __name__ == "__main__":
    sys.exit(run_checks([("ase", check_ase), ("ovito", check_ovito)]))
