"""Reproduce the study's figures (MODEL.md section 7): one PNG and one CSV per study."""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from ._design import NO_STOP, SAME_AS_LEFT, Design
from ._plots import OKABE_ITO, draw_grasp
from ._sweep import grasp_range, immobilized_range, parse_range, sweep

from typing import NamedTuple


class Grids(NamedTuple):
    """The grids of the studies (MODEL.md section 1 by default); range specs are start:stop:step."""

    radii: str = "4:12:0.2"
    bases: str = "2:14:1"
    rhos: str = "0.5:2.0:0.1"
    qk_radii: tuple = (4.0, 6.0, 8.0, 10.0, 12.0)
    qk_rhos: str = "0.5:2.0:0.025"
    immobilized_bases: tuple = (9.0, 6.0, 4.0)


#: Every study runs in chunks of exactly this size: one compilation serves them all.
CHUNK = 1024

#: The configurations drawn for study 5.
DRAWINGS = (
    ("four-point", 10.0, Design(base=6.0, rho=1.0)),
    ("five-point", 7.4, Design(base=6.0, rho=1.4)),
    ("on a stop", 5.4, Design(base=2.0, rho=2.0, stop_left=0.40, stop_right=0.35)),
    ("immobilized by both stops", 7.0, Design(base=4.0, rho=1.6, stop_left=0.40, stop_right=0.35)),
    ("immobilized by palm and stop", 7.0, Design(base=6.0, rho=1.4, stop_left=0.60, stop_right=0.55)),
    ("failed", 7.6, Design(base=8.0, rho=1.3)),
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def study1(out: Path, grids=Grids(), chunk_size=CHUNK, progress=None):
    """Study 1: max(O_r) over (rho, b_r), no stops; left every grasp, right fragile grasps hidden."""
    plt = _plt()
    df = sweep(grids.radii, grids.bases, grids.rhos, chunk_size=chunk_size, progress=progress, exact_chunks=True)
    gr = grasp_range(df)[["base", "rho", "max_radius", "n_graspable", "graspable_radii", "contiguous_max_radius", "n_fragile"]]
    robust = grasp_range(df, include_fragile=False)
    gr = gr.assign(
        max_radius_robust=robust["max_radius"].to_numpy(),
        contiguous_max_radius_robust=robust["contiguous_max_radius"].to_numpy(),
        graspable_radii=[" ".join(f"{r:g}" for r in v) for v in gr.graspable_radii],
    )
    gr.to_csv(out / "study1_max_radius.csv", index=False)
    bases, rhos = parse_range(grids.bases, "base"), parse_range(grids.rhos, "rho")
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), dpi=150)
    for ax, col, what in zip(axes, ("max_radius", "max_radius_robust"), ("every grasp", "fragile grasps hidden")):
        m = gr.pivot(index="base", columns="rho", values=col).reindex(index=bases, columns=rhos).to_numpy()
        mesh = _max_radius_panel(ax, rhos, bases, m)
        ax.set_title(f"Study 1: largest object grasped, {what} (no stops; $O_r$ grid {grids.radii})", fontsize=9)
    nf = gr.pivot(index="base", columns="rho", values="n_fragile").reindex(index=bases, columns=rhos).to_numpy()
    ib, ir = np.nonzero(nf > 0)
    axes[0].plot(rhos[ir], bases[ib], "x", color=OKABE_ITO[5], ms=4, label=f"has fragile grasps ({len(ib)} designs)")
    axes[0].legend(loc="upper right", fontsize=7)
    fig.colorbar(mesh, ax=axes, label="largest graspable radius max($O_r$) [$r_1$]")
    fig.savefig(out / "study1_max_radius.png")
    plt.close(fig)
    return [out / "study1_max_radius.png", out / "study1_max_radius.csv"], df


def _max_radius_panel(ax, rhos, bases, m):
    mesh = ax.pcolormesh(rhos, bases, np.ma.masked_invalid(m), cmap="viridis", shading="nearest", vmin=4, vmax=12)
    cs = ax.contour(rhos, bases, np.nan_to_num(m, nan=0.0), levels=np.arange(5, 12.1, 1), colors="white", linewidths=0.7)
    ax.clabel(cs, fmt="%g", fontsize=7)
    best = np.nanmax(m)
    ib, ir = np.argwhere(m == best).T
    ax.plot(rhos[ir], bases[ib], "*", color=OKABE_ITO[6], ms=12, mec="white", label=f"max(O_r) = {best:g} ({len(ib)} design{'s' if len(ib) > 1 else ''})")
    ax.set_xlabel(r"torque ratio $\rho = r_2/r_1$")
    ax.set_ylabel("palm width $b_r$ [$r_1$]")
    ax.legend(loc="upper right", fontsize=7)
    return mesh


def study2(out: Path, grids=Grids(), chunk_size=CHUNK, progress=None):
    plt = _plt()
    df = sweep(list(grids.qk_radii), 9.0, grids.qk_rhos, chunk_size=chunk_size, progress=progress, exact_chunks=True)
    table = df[["radius", "rho", "outcome", "Q_k"]]
    table.to_csv(out / "study2_qk.csv", index=False)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=150)
    markers = {"four_point": "o", "five_point": "s"}
    for k, r in enumerate(grids.qk_radii):
        sub = table[table.radius == r].sort_values("rho")
        ax.plot(sub.rho, sub.Q_k, "-", color=OKABE_ITO[(k + 1) % 8], lw=1.5, label=f"$O_r$ = {r:g}")
        for o, mk in markers.items():
            s = sub[sub.outcome == o]
            ax.plot(s.rho, s.Q_k, mk, color=OKABE_ITO[(k + 1) % 8], ms=3, ls="none")
    ax.set_yscale("log")
    ax.set_xlabel(r"torque ratio $\rho = r_2/r_1$")
    ax.set_ylabel(r"grasp strength $Q_k = \det K_g$ [$(T/r_1)^2$]")
    ax.set_title("Study 2: $Q_k$ against $\\rho$, $b_r$ = 9, no stops (o four-point, s five-point; gaps: failed)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "study2_qk.png")
    plt.close(fig)
    return [out / "study2_qk.png", out / "study2_qk.csv"], df


def _immobilized_figure(out: Path, grids, name, bases, stops, title, chunk_size, progress):
    plt = _plt()
    frames = []
    for b in bases:
        frames.append(sweep(grids.radii, b, grids.rhos, stops=stops, chunk_size=chunk_size, progress=progress, exact_chunks=True))
    import pandas as pd

    df = pd.concat(frames, ignore_index=True)
    im = immobilized_range(df)[["base", "rho", "stop_left", "stop_right", "min_radius", "max_radius", "n_immobilized", "immobilized_radii"]]
    im = im.assign(immobilized_radii=[" ".join(f"{r:g}" for r in v) for v in im.immobilized_radii])
    im.to_csv(out / f"{name}.csv", index=False)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=150)
    width = 0.1 / (len(bases) + 1)
    for k, b in enumerate(bases):
        sub = df[(df.base == b) & (df.outcome == "immobilized")]
        off = (k - (len(bases) - 1) / 2) * width
        ax.plot(sub.rho + off, sub.radius, "s", ms=3.2, color=OKABE_ITO[[5, 1, 3][k % 3]], label=f"$b_r$ = {b:g}", ls="none")
    ax.set_xlabel(r"torque ratio $\rho = r_2/r_1$")
    ax.set_ylabel("immobilized object radius $O_r$ [$r_1$]")
    ax.set_title(title, fontsize=9)
    ax.set_ylim(3.8, 12.2)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="each square: one immobilized $O_r$", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png")
    plt.close(fig)
    return [out / f"{name}.png", out / f"{name}.csv"], df


def study3(out, grids=Grids(), chunk_size=CHUNK, progress=None):
    title = "Study 3: radii immobilized, stops 0.40/0.35 rad"
    return _immobilized_figure(out, grids, "study3_immobilized", grids.immobilized_bases, (0.40, 0.35), title, chunk_size, progress)


def study4(out, grids=Grids(), chunk_size=CHUNK, progress=None):
    title = "Study 4: radii immobilized, $b_r$ = 6, stops 0.60/0.55 rad"
    return _immobilized_figure(out, grids, "study4_immobilized", (6.0,), (0.60, 0.55), title, chunk_size, progress)


def study5(out: Path, chunk_size=CHUNK):
    import pandas as pd

    from ._analyze import analyze
    from ._report import to_dict

    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(13, 9), dpi=130)
    rows = []
    # all drawings in one batch of the studies' chunk size (no extra compilation)
    def value(d, k):
        v = getattr(d, k)
        if v is None:  # no stop; a right-finger field that is unset is "same as the left finger"
            return NO_STOP if k in ("stop_left", "stop_right") else SAME_AS_LEFT
        return float(v)

    fields = {k: np.resize(np.asarray([value(d, k) for _, _, d in DRAWINGS]), chunk_size) for k in Design._fields}
    radii = np.resize(np.asarray([r for _, r, _ in DRAWINGS]), chunk_size)
    batch = analyze(Design(**fields), radii)
    for k, (ax, (label, r, d)) in enumerate(zip(axes.ravel(), DRAWINGS)):
        a = jax.tree_util.tree_map(lambda x: x[k], batch)
        draw_grasp(ax, d, r, a)
        rec = to_dict(a)
        rows.append(
            dict(
                case=label, radius=r, base=d.base, rho=d.rho, stop_left=d.stop_left, stop_right=d.stop_right, outcome=rec["outcome"],
                x=a.position[0], y=a.position[1], **{f"theta{i + 1}": a.theta[i] for i in range(4)}, **{f"f{i + 1}": a.contact_forces[i] for i in range(4)},
                palm_force=a.palm_force, Q_k=a.Q_k, H_min=a.holding_force[3],
            )
        )
    fig.suptitle("Study 5: equilibria drawn to scale (arrows: real contact forces on the disc, units of T)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "study5_configurations.png")
    plt.close(fig)
    pd.DataFrame(rows).astype({k: float for k in ("x", "y", "palm_force", "Q_k", "H_min")}).to_csv(out / "study5_configurations.csv", index=False)
    return [out / "study5_configurations.png", out / "study5_configurations.csv"], None


def reproduce(out_dir, grids: Grids = Grids(), chunk_size=CHUNK, progress=None, log=print):
    """Run studies 1-5 on ``grids`` and write their PNG and CSV files into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, fn in enumerate((study1, study2, study3, study4), start=1):
        t = time.perf_counter()
        files, _ = fn(out, grids, chunk_size=chunk_size, progress=progress)
        paths += files
        log(f"study {k}: {time.perf_counter() - t:6.1f} s -> " + ", ".join(str(f) for f in files))
    t = time.perf_counter()
    files, _ = study5(out, chunk_size)
    paths += files
    log(f"study 5: {time.perf_counter() - t:6.1f} s -> " + ", ".join(str(f) for f in files))
    return paths
