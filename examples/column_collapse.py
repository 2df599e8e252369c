"""A scene of one's own, run from Python: a column of beads collapses into a heap.

Builds the model by hand (particles, contact law, walls), steps it with ``taichi_dem.Simulation``
with a callback every 200 steps recording the kinetic energy, plots that with matplotlib, renders
a side view and extracts the heap's surface profile z(x) and slope from the image.

    python examples/column_collapse.py [--out DIR] [--threads N]

Writes DIR/energy.png, DIR/side.png (with its scale metadata) and DIR/profile.png; prints one
JSON line (angle, particles, times). About 20 s on one CPU thread, most of it Taichi compiling.
"""
import argparse
import json
import os
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import taichi_dem as td  # noqa: E402
from taichi_dem.analysis.profile import analyze_profile  # noqa: E402

R = 0.002            # m, bead radius
BOX = (0.08, 0.012)  # m, box length (x) and depth (y)


def column_model(n_x=6, n_y=2, n_z=14, seed=1) -> td.Model:
    """Beads on a jittered lattice in a column against the x = 0 wall, in a box open at the top."""
    rng = np.random.default_rng(seed)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(n_x), np.arange(n_y), np.arange(n_z), indexing="ij"))
    pos = np.stack([R + 2.05 * R * i, 1.5 * R + 2.2 * R * j, R + 2.05 * R * k], axis=1)
    pos[:, :2] += rng.uniform(-0.05 * R, 0.05 * R, (len(pos), 2))
    law = td.ContactLaw.uniform(1, restitution=0.5, contact_time=5e-4, friction=0.5)
    walls = [td.Plane((0, 0, 0), (0, 0, 1), moves=False, name="floor"),
             td.Plane((0, 0, 0), (1, 0, 0), moves=False, name="left"),
             td.Plane((BOX[0], 0, 0), (-1, 0, 0), moves=False, name="right"),
             td.Plane((0, 0, 0), (0, 1, 0), moves=False, name="front"),
             td.Plane((0, BOX[1], 0), (0, -1, 0), moves=False, name="back")]
    return td.Model(particles=td.Particles(position=pos, radius=R, half_shaft=0.0, density=2500.0, species=0),
                    contact=law, dt=5e-5, planes=walls,
                    container=dict(kind="box", lo=[0.0, 0.0, 0.0], hi=[BOX[0], BOX[1], 2 * R * n_z + 2 * R]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="examples/out")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--duration", type=float, default=0.5, help="simulated seconds")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()

    sim = td.Simulation(column_model(), threads=args.threads)
    energy = []                               # (t, kinetic energy) every 200 steps
    sim.every(200, lambda s: energy.append((s.time, s.energies()["kinetic"])))
    sim.run(args.duration)

    t, ek = np.array(energy).T
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.semilogy(t, ek)
    ax.set(xlabel="t (s)", ylabel="kinetic energy (J)", title="column collapse")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "energy.png"), dpi=100)
    plt.close(fig)

    image, meta = sim.render(os.path.join(args.out, "side.png"), view="side", width=640, height=320)
    prof = analyze_profile(image, meta)
    fig, ax = plt.subplots(figsize=(5, 2.5))
    ax.plot(prof["x"] * 1e3, prof["z"] * 1e3, ".", ms=2)
    ax.set(xlabel="x (mm)", ylabel="z (mm)", aspect="equal", title=f"surface, {prof['angle_deg']:.1f} deg")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "profile.png"), dpi=100)
    plt.close(fig)

    s = sim.state()
    print(json.dumps(dict(n_particles=sim.n, sim_time=sim.time, angle_deg=prof["angle_deg"],
                          max_height=float((s["position"][:, 2] + s["radius"]).max()),
                          profile_max_height=float(np.nanmax(prof["z"])),
                          kinetic_energy=float(ek[-1]), wall_time=time.perf_counter() - t0)))


if __name__ == "__main__":
    main()
