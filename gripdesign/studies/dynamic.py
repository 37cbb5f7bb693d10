"""Maps of dynamic closings: the safe closing speed over (rho, b_r) per radius (study 7), and drawings of end states.

:func:`safe_map` runs :func:`gripdesign.safe_closing` on the Cartesian grid radius x b_r x rho
(one batch); :func:`study7` maps it at the study radii and lists the designs that no speed
saves; :func:`draw_closing_end` draws a dynamic closing's end state to scale, and
:func:`draw_examples` a row of them (one per class of a grid run).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gripdesign.design import NO_STOP, Design
from gripdesign.io.ranges import parse_range
from gripdesign.plots import OKABE_ITO, _capsule, pyplot


def safe_points(radius, base, rho, stops=None, **kwargs):
    """A DataFrame of :func:`gripdesign.safe_closing` at the points (``radius``, ``base``, ``rho``) (equal-length
    arrays; ``stops``: (left, right) or None): columns radius, base, rho, status (name), factor, unsafe_factor,
    margin, complete_outcome. ``kwargs``: safe_closing's."""
    import pandas as pd

    from gripdesign.dynamics.safe import SAFE_STATUSES, safe_closing

    r, b, p = (np.asarray(a, float).ravel() for a in (radius, base, rho))
    kw = {} if stops is None else dict(stop_left=np.full(r.size, NO_STOP if stops[0] is None else float(stops[0])),
                                       stop_right=np.full(r.size, NO_STOP if stops[1] is None else float(stops[1])))
    res = safe_closing(Design(base=b, rho=p, **kw), r, **kwargs)
    return pd.DataFrame(dict(radius=r, base=b, rho=p, status=[SAFE_STATUSES[int(s)] for s in np.ravel(res.status)],
                             factor=np.ravel(res.factor), unsafe_factor=np.ravel(res.unsafe_factor), margin=np.ravel(res.margin),
                             complete_outcome=np.ravel(res.complete_outcome)))


def grid_points(radii, bases, rhos):
    """(radius, base, rho) flat arrays of the Cartesian grid radius x base x rho (rho fastest)."""
    r, b, p = np.meshgrid(np.asarray(radii, float), np.asarray(bases, float), np.asarray(rhos, float), indexing="ij")
    return r.ravel(), b.ravel(), p.ravel()


def safe_map(radii, bases, rhos, stops=None, **kwargs):
    """:func:`safe_points` over the grid radius x base x rho (one batch); ``kwargs``: safe_closing's."""
    return safe_points(*grid_points(radii, bases, rhos), stops=stops, **kwargs)


def _panel(ax, df, radius, bases, rhos, vmax):
    """One radius: the margin over (rho, b_r); hatched where no speed saves the grasp, blank where there is no grasp."""
    sub = df[np.isclose(df.radius, radius)]
    grid = np.full((len(bases), len(rhos)), np.nan)
    none = np.zeros_like(grid, bool)
    for row in sub.itertuples():
        i, j = int(np.argmin(np.abs(bases - row.base))), int(np.argmin(np.abs(rhos - row.rho)))
        grid[i, j] = row.margin if np.isfinite(row.margin) else np.nan
        none[i, j] = row.status == "no_speed_saves"
    ext = (rhos[0] - 0.05, rhos[-1] + 0.05, bases[0] - 0.5, bases[-1] + 0.5)
    im = ax.imshow(grid, origin="lower", aspect="auto", extent=ext, vmin=0.0, vmax=vmax, cmap="viridis")
    every = np.zeros_like(none)
    for row in sub.itertuples():
        if row.status == "every_speed_safe":
            every[int(np.argmin(np.abs(bases - row.base))), int(np.argmin(np.abs(rhos - row.rho)))] = True
    for mask, kw, label in ((none, dict(marker="x", color=OKABE_ITO[6], s=22), "no speed saves it"),
                            (every, dict(marker="o", facecolor="white", edgecolor="k", linewidths=0.5, s=10), "safe at every tested speed (a lower bound)")):
        ii, jj = np.nonzero(mask)
        if ii.size:
            ax.scatter(rhos[jj], bases[ii], label=label, **kw)
    ax.set_title(f"$O_r$ = {radius:g}", fontsize=9)
    ax.set_xlabel(r"$\rho$")
    ax.set_ylabel("$b_r$")
    return im


#: Study 7's search: the damping factors searched (a factor on ``QUASI_STATIC``'s damping) and the bisections of log f.
STUDY7_SEARCH = dict(lo=0.01, hi=1.0, iterations=4)


def study7_grid(grids=None):
    """(radii, bases, rhos) of study 7: the radii ``grids.qk_radii`` over the grid's b_r and rho (default :class:`Grids`)."""
    from gripdesign.studies.reproduce import Grids

    grids = Grids() if grids is None else grids
    bases, rhos = (np.asarray(parse_range(s, n), float) for s, n in ((grids.bases, "bases"), (grids.rhos, "rhos")))
    return [float(r) for r in grids.qk_radii], bases, rhos


def draw_map(path, df, radii, bases, rhos, lo: float, hi: float):
    """The margin log10(hi / f_safe) over (rho, b_r), one panel per radius of ``radii``, from a :func:`safe_points`
    DataFrame: crosses where no speed in [lo, hi] saves the grasp, open dots where every tested speed is safe, blank
    where the complete model holds no disc. Writes ``path`` and returns it."""
    bases, rhos = np.asarray(bases, float), np.asarray(rhos, float)
    plt = pyplot()
    fig, axes = plt.subplots(1, len(radii), figsize=(3.2 * len(radii) + 1.2, 3.6), dpi=130, squeeze=False)
    for ax, r in zip(axes[0], radii):
        im = _panel(ax, df, r, bases, rhos, float(np.log10(hi / lo)))
    fig.colorbar(im, ax=list(axes[0]), label=r"$\log_{10}(f_{hi} / f_{safe})$: decades of speed-up")
    legend = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(lab, h)
    if legend:
        fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=len(legend), fontsize=8, bbox_to_anchor=(0.5, -0.08))
    fig.suptitle(f"Study 7: the lightest damping that keeps the quasi-static grasp\n(a factor on the validation hand's, searched in {lo:g} .. {hi:g}; "
                 "blank: no quasi-static grasp)", fontsize=9, y=1.1)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def study7(out: Path, grids=None, progress=None, lo: float = STUDY7_SEARCH["lo"], hi: float = STUDY7_SEARCH["hi"],
           iterations: int = STUDY7_SEARCH["iterations"], threads: int | None = None):
    """Study 7: the safe closing speed, log10(hi / f_safe) over (rho, b_r) at the radii ``grids.qk_radii``
    (no stops), with the designs that no speed in [lo, hi] saves; writes study7_safe_closing.png/.csv
    and study7_no_speed_saves.csv. The same grid and search as ``benchmarks/safe_map.py``. Returns (paths, the DataFrame)."""
    radii, bases, rhos = study7_grid(grids)
    df = safe_map(radii, bases, rhos, lo=lo, hi=hi, iterations=iterations, threads=threads)
    out = Path(out)
    draw_map(out / "study7_safe_closing.png", df, radii, bases, rhos, lo, hi)
    df.to_csv(out / "study7_safe_closing.csv", index=False)
    df[df.status == "no_speed_saves"].to_csv(out / "study7_no_speed_saves.csv", index=False)
    return [out / "study7_safe_closing.png", out / "study7_safe_closing.csv", out / "study7_no_speed_saves.csv"], df


def draw_closing_end(ax, design: Design, radius: float, theta, position, *, title=None):
    """Draw a dynamic closing's end state (joint angles ``theta`` (4,), disc centre ``position`` (2,), r1) to scale."""
    import matplotlib.patches as mpatches

    from gripdesign.models.complete.constraints import link_segments

    q = np.concatenate([np.asarray(theta, float), np.asarray(position, float)])
    starts, ends = (np.asarray(a, float) for a in link_segments(q, design))
    t = max(float(design.thickness), 0.05)
    span = float(design.base) / 2 + float(design.l1) + float(design.l2)
    ax.add_patch(mpatches.Rectangle((-span, -1.2), 2 * span, 1.2, facecolor="#dddddd", edgecolor="#555555", hatch="//", lw=0.8))
    for k in range(4):
        _capsule(ax, starts[k], ends[k], t, facecolor=OKABE_ITO[2] if k < 2 else OKABE_ITO[1], edgecolor="k", lw=0.8, alpha=0.9)
    ax.add_patch(mpatches.Circle(q[4:], float(radius), facecolor="#f4f4f4", edgecolor="k", lw=1.0))
    pts = np.concatenate([starts, ends, [q[4:] + float(radius), q[4:] - float(radius)]])
    pad = 1.0 + t
    ax.set_xlim(min(pts[:, 0].min(), -span) - pad, max(pts[:, 0].max(), span) + pad)
    ax.set_ylim(-1.5, max(pts[:, 1].max(), 2 * float(radius)) + pad)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    if title:
        ax.set_title(title, fontsize=8)


def draw_examples(path, examples, stops=None, suptitle=""):
    """:func:`draw_closing_end` drawings, three to a row: ``examples`` a list of (title, example dict with radius, base,
    rho, theta, position) as ``benchmarks/dynamic_grid.py`` writes them."""
    plt = pyplot()
    n = max(1, len(examples))
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows + 0.4), dpi=120, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    for ax, (title, ex) in zip(axes.ravel(), examples):
        kw = {} if stops is None else dict(stop_left=float(stops[0]), stop_right=float(stops[1]))
        d = Design(base=float(ex["base"]), rho=float(ex["rho"]), **kw)
        draw_closing_end(ax, d, ex["radius"], ex["theta"], ex["position"], title=f"{title.replace(' vs ', chr(10) + 'vs ').replace(' (another', chr(10) + '(another')}\n(O_r, b_r, rho) = ({ex['radius']:g}, {ex['base']:g}, {ex['rho']:g})")
    fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
