"""Round shapes against the disc on the study grid: the complete model's shape path reduces to the disc.

    python benchmarks/shape_identity.py [--every K] [--out PATH]

On the study grid (O_r 4..12 step 0.2, b_r 2..14 step 1, rho 0.5..2.0 step 0.1: 8528 points,
no stops), every K-th point (``--every``, default 1):

- ``gd.analyze_complete(design, gd.Box(2R, 2R, R))`` and ``(design, gd.Ellipse(R, R))`` against
  ``gd.analyze_complete(design, R)``: the public route, which takes a round shape as its disc
  (every reported field compared bit for bit);
- the shape kernel itself (``analyze_shape(..., turn=False)``: the ellipse's contact geometry
  with its inner root, the closing and the KKT polish in seven coordinates, the rotation held)
  on ``Ellipse(R, R)`` against the disc model: outcomes, and the largest position and link-force
  differences where both hold, a grasp that is the disc's mirror image (x -> -x: a symmetric design's
  two grasps with one proximal link lifted, between which rounding picks) counted apart.

Writes ``benchmarks/results/shape_identity.json`` (rendered into docs/objects.md by
``python benchmarks/report.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FIELDS = ("outcome", "position", "theta", "link_forces", "palm_force", "stiffness", "holding_force", "immobilized")


def _grid(every):
    import gripdesign as gd
    from gripdesign.drivers.sweep.sources import grid

    g = grid("4:12:0.2", "2:14:1", "0.5:2.0:0.1")
    idx = np.arange(0, len(g["radius"]), every)
    return gd.Design(base=g["base"][idx], rho=g["rho"][idx]), g["radius"][idx]


def compare(every: int) -> dict:
    import jax

    import gripdesign as gd
    from gripdesign.models.complete.shape_analysis import analyze_shape

    design, r = _grid(every)
    as_np = lambda t: jax.tree_util.tree_map(np.asarray, t)  # noqa: E731
    disc = as_np(gd.analyze_complete(design, r))
    routed = {}
    for name, obj in (("box", gd.Box(2 * r, 2 * r, r)), ("ellipse", gd.Ellipse(r, r))):
        got = as_np(gd.analyze_complete(design, obj))
        routed[name] = all(np.array_equal(getattr(got, f), getattr(disc, f), equal_nan=True) for f in FIELDS)
    t0 = time.perf_counter()
    ell = as_np(analyze_shape(design, gd.Ellipse(r, r), turn=False))
    seconds = time.perf_counter() - t0
    held = (disc.outcome != gd.Outcome.FAILED) & (ell.outcome != gd.Outcome.FAILED)
    differ = np.flatnonzero(ell.outcome != disc.outcome)

    # a symmetric design whose grasp lifts one proximal link has two mirror-image grasps; the disc
    # model keeps its closing symmetric to the bit until the nudge picks the side, the shape kernel
    # does not, so rounding may pick the other one: compared as mirror images there
    pos_d, pos_e = disc.position, ell.position
    mirrored = held & (np.max(np.abs(pos_e - pos_d), axis=1) > 1e-6) & (np.abs(pos_e[:, 0] + pos_d[:, 0]) < 1e-8) & (np.abs(pos_e[:, 1] - pos_d[:, 1]) < 1e-8)
    same = held & ~mirrored

    def gap(a, b):
        return float(np.max(np.abs(a[same] - b[same]))) if same.any() else 0.0

    return dict(points=int(r.size), every=every, routed_bit_equal=routed, outcomes_equal=int(np.sum(ell.outcome == disc.outcome)),
                held=int(np.sum(disc.outcome != gd.Outcome.FAILED)), max_position_diff=gap(ell.position, disc.position),
                max_link_force_diff=gap(ell.link_forces, disc.link_forces), mirror_images=int(mirrored.sum()),
                mirror_examples=[dict(radius=float(r[i]), base=float(design.base[i]), rho=float(design.rho[i]), disc_x=float(pos_d[i, 0]),
                                      ellipse_x=float(pos_e[i, 0])) for i in np.flatnonzero(mirrored)[:10]],
                shape_path_seconds=seconds,
                outcome_differences=[dict(radius=float(r[i]), base=float(design.base[i]), rho=float(design.rho[i]),
                                          disc=gd.COMPLETE_OUTCOMES[int(disc.outcome[i])], ellipse=gd.COMPLETE_OUTCOMES[int(ell.outcome[i])])
                                     for i in differ[:20]])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--every", type=int, default=1)
    p.add_argument("--out", default=os.path.join(HERE, "results", "shape_identity.json"))
    args = p.parse_args(argv)
    row = compare(args.every)
    print(json.dumps(row), flush=True)
    with open(args.out, "w") as fh:
        json.dump(dict(benchmark="shape_identity", **row), fh, indent=1)


if __name__ == "__main__":
    main()
