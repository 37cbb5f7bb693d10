"""Reproduce the study's figures (docs/model.md section 7): one PNG and one CSV per study, and study 6, the stop-pair map."""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import numpy as np

from gripdesign.design import NO_STOP, SAME_AS_LEFT, Design
from gripdesign.models.protocol import get_model
from gripdesign.plots import OKABE_ITO, draw_grasp, pyplot, separate_labels
from gripdesign.drivers.sweep import grasp_range, immobilized_range, sweep
from gripdesign.io.ranges import parse_range

from typing import NamedTuple


class Grids(NamedTuple):
    """The grids of the studies (docs/model.md section 1 by default); range specs are start:stop:step."""

    radii: str = "4:12:0.2"
    bases: str = "2:14:1"
    rhos: str = "0.5:2.0:0.1"
    qk_radii: tuple = (4.0, 6.0, 8.0, 10.0, 12.0)
    qk_rhos: str = "0.5:2.0:0.025"
    immobilized_bases: tuple = (9.0, 6.0, 4.0)
    stop_bases: tuple = (4.0, 6.0, 9.0)
    stops: str = "0:0.9:0.1"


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


def _label(model) -> str:
    m = get_model(model)
    return f" ({m.name} model)" if m.file_tag else ""


def _tag(model) -> str:
    """File-name suffix of a model's tables and figures (the model's ``file_tag``: none for the study model)."""
    return get_model(model).file_tag


def _sweep(model, chunk_size, *args, **kw):
    """A study's sweep in ``model``. A model of exact chunks (the study's) pads every chunk to
    ``chunk_size`` (one compilation); one that buckets its batches itself (the complete model)
    gets them unpadded and at least :data:`POOLED_CHUNK` long (its task pools refill lanes within
    a chunk, not across chunks)."""
    m = get_model(model)
    if m.exact_chunks:
        return sweep(*args, chunk_size=chunk_size, exact_chunks=True, model=m.name, **kw)
    return sweep(*args, chunk_size=max(chunk_size, POOLED_CHUNK), model=m.name, **kw)


#: Smallest chunk of a study sweep in a model that buckets its batches itself.
POOLED_CHUNK = 4096


def study1(out: Path, grids=Grids(), chunk_size=CHUNK, progress=None, model="study"):
    """Study 1: max(O_r) over (rho, b_r), no stops; left every grasp, right fragile grasps hidden."""
    plt = pyplot()
    df = _sweep(model, chunk_size, grids.radii, grids.bases, grids.rhos, progress=progress)
    gr = grasp_range(df)[["base", "rho", "max_radius", "n_graspable", "graspable_radii", "contiguous_max_radius", "n_fragile"]]
    robust = grasp_range(df, include_fragile=False)
    gr = gr.assign(
        max_radius_robust=robust["max_radius"].to_numpy(),
        contiguous_max_radius_robust=robust["contiguous_max_radius"].to_numpy(),
        graspable_radii=[" ".join(f"{r:g}" for r in v) for v in gr.graspable_radii],
    )
    tag = _tag(model)
    gr.to_csv(out / f"study1_max_radius{tag}.csv", index=False)
    bases, rhos = parse_range(grids.bases, "base"), parse_range(grids.rhos, "rho")
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), dpi=150, layout="constrained")
    for ax, col, what in zip(axes, ("max_radius", "max_radius_robust"), ("every grasp", "fragile grasps hidden")):
        m = gr.pivot(index="base", columns="rho", values=col).reindex(index=bases, columns=rhos).to_numpy()
        mesh = _max_radius_panel(ax, rhos, bases, m)
        ax.set_title(what, fontsize=9)
    fig.suptitle(f"Study 1{_label(model)}: largest object grasped (no stops; $O_r$ grid {grids.radii})", fontsize=10)
    nf = gr.pivot(index="base", columns="rho", values="n_fragile").reindex(index=bases, columns=rhos).to_numpy()
    ib, ir = np.nonzero(nf > 0)
    axes[0].plot(rhos[ir], bases[ib], "x", color=OKABE_ITO[5], ms=4, label=f"has fragile grasps ({len(ib)} designs)")
    axes[0].legend(loc="upper right", fontsize=7)
    fig.colorbar(mesh, ax=axes, label="largest graspable radius max($O_r$) [$r_1$]")
    fig.savefig(out / f"study1_max_radius{tag}.png")
    plt.close(fig)
    return [out / f"study1_max_radius{tag}.png", out / f"study1_max_radius{tag}.csv"], gr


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


def study2(out: Path, grids=Grids(), chunk_size=CHUNK, progress=None, model="study"):
    plt = pyplot()
    df = _sweep(model, chunk_size, list(grids.qk_radii), 9.0, grids.qk_rhos, progress=progress)
    tag = _tag(model)
    table = df[["radius", "rho", "outcome", "Q_k"] + (["contact_mode"] if "contact_mode" in df.columns else [])]
    table.to_csv(out / f"study2_qk{tag}.csv", index=False)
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
    ax.set_title(f"Study 2{_label(model)}: $Q_k$ against $\\rho$, $b_r$ = 9, no stops\n(o four-point, s five-point; gaps: failed)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / f"study2_qk{tag}.png")
    plt.close(fig)
    return [out / f"study2_qk{tag}.png", out / f"study2_qk{tag}.csv"], table


def _immobilized_figure(out: Path, grids, name, bases, stops, title, chunk_size, progress, model="study"):
    plt = pyplot()
    import pandas as pd

    df = pd.concat([_sweep(model, chunk_size, grids.radii, b, grids.rhos, stops=stops, progress=progress) for b in bases], ignore_index=True)
    if "immobilized" not in df.columns:
        df["immobilized"] = df["outcome"].astype(str) == "immobilized"
    im = immobilized_range(df)[["base", "rho", "stop_left", "stop_right", "min_radius", "max_radius", "n_immobilized", "immobilized_radii"]]
    im = im.assign(immobilized_radii=[" ".join(f"{r:g}" for r in v) for v in im.immobilized_radii])
    name = name + _tag(model)
    title = title.replace(":", _label(model) + ":", 1)
    im.to_csv(out / f"{name}.csv", index=False)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=150)
    width = 0.1 / (len(bases) + 1)
    for k, b in enumerate(bases):
        sub = df[(df.base == b) & df.immobilized.astype(bool)]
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


def study3(out, grids=Grids(), chunk_size=CHUNK, progress=None, model="study"):
    title = "Study 3: radii immobilized, stops 0.40/0.35 rad"
    return _immobilized_figure(out, grids, "study3_immobilized", grids.immobilized_bases, (0.40, 0.35), title, chunk_size, progress, model)


def study4(out, grids=Grids(), chunk_size=CHUNK, progress=None, model="study"):
    title = "Study 4: radii immobilized, $b_r$ = 6, stops 0.60/0.55 rad"
    return _immobilized_figure(out, grids, "study4_immobilized", (6.0,), (0.60, 0.55), title, chunk_size, progress, model)


def _drawing_value(d, k):
    v = getattr(d, k)
    if v is None:  # no stop; a right-finger field that is unset is "same as the left finger"
        return NO_STOP if k in ("stop_left", "stop_right") else SAME_AS_LEFT
    return float(v)


def study5(out: Path, chunk_size=CHUNK, model="study"):
    if not get_model(model).exact_chunks:
        return _study5_other(out, model)
    import pandas as pd

    from gripdesign.models.study.analysis import analyze
    from gripdesign.models.report import to_dict

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 9), dpi=130)
    rows = []
    # all drawings in one batch of the studies' chunk size (no extra compilation)
    fields = {k: np.resize(np.asarray([_drawing_value(d, k) for _, _, d in DRAWINGS]), chunk_size) for k in Design._fields}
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
    separate_labels(fig)
    fig.savefig(out / "study5_configurations.png")
    plt.close(fig)
    pd.DataFrame(rows).astype({k: float for k in ("x", "y", "palm_force", "Q_k", "H_min")}).to_csv(out / "study5_configurations.csv", index=False)
    return [out / "study5_configurations.png", out / "study5_configurations.csv"], [jax.tree_util.tree_map(lambda x: x[k], batch) for k in range(len(DRAWINGS))]


def _study5_other(out: Path, model: str):
    """Study 5 in another model (the complete one): the same six configurations, closed from the open pose."""
    import pandas as pd

    from gripdesign.plots import draw_complete_grasp

    plt = pyplot()
    m = get_model(model)
    fields = {k: np.asarray([_drawing_value(d, k) for _, _, d in DRAWINGS]) for k in Design._fields}
    batch = m.analyze(Design(**fields), np.asarray([r for _, r, _ in DRAWINGS]))
    results = [jax.tree_util.tree_map(lambda x: np.asarray(x[k]), batch) for k in range(len(DRAWINGS))]
    fig, axes = plt.subplots(2, 3, figsize=(13, 9.5), dpi=130)
    rows = []
    for ax, (label, r, d), a in zip(axes.ravel(), DRAWINGS, results):
        draw_complete_grasp(ax, d, r, a)
        rec = m.to_dict(a)
        x, y = rec["position"] if rec["position"] is not None else (np.nan, np.nan)
        rows.append(dict(case=label, radius=r, base=d.base, rho=d.rho, stop_left=d.stop_left, stop_right=d.stop_right, outcome=rec["outcome"],
                         contact_mode=rec["contact_mode"], immobilized=rec["immobilized"], x=x, y=y, Q_k=rec["Q_k"],
                         H_min=(rec["holding_force"] or {}).get("min", 0.0)))
    fig.suptitle(f"Study 5 ({model} model): the same configurations, closed from the open pose (pale: a link out of contact)", fontsize=10)
    fig.tight_layout()
    separate_labels(fig)
    tag = _tag(model)
    fig.savefig(out / f"study5_configurations{tag}.png")
    plt.close(fig)
    pd.DataFrame(rows).astype({k: float for k in ("x", "y", "Q_k", "H_min")}).to_csv(out / f"study5_configurations{tag}.csv", index=False)
    return [out / f"study5_configurations{tag}.png", out / f"study5_configurations{tag}.csv"], results


# ----------------------------------------------------------------------------- study 6: the stop-pair map

#: The stop pairs of the study (studies 3 and 4), marked on study 6's map.
STUDY_PAIRS = ((0.40, 0.35), (0.60, 0.55))


def stop_pair_table(df, radius_step: float):
    """Per (base, rho, stop_left, stop_right): the immobilized set of O_r and how firmly it is held.

    Columns: n_immobilized, immobilized_range = n_immobilized * ``radius_step`` (the length of the
    immobilized set on the radius grid, units of r1), min_radius, max_radius, and over the
    immobilized radii: H_min_min (the smallest holding force H_min, units of T), H_+x, H_-x, H_+y
    (medians), x_held (fraction with both H(+x) > 0 and H(-x) > 0), n_stop_stop (radii immobilized
    by the two stops rather than a stop and the palm). NaN where nothing is immobilized.
    """
    keys = ["base", "rho", "stop_left", "stop_right"]
    imm = df["outcome"].astype(str).to_numpy() == "immobilized"
    sub = df.loc[imm, keys + ["radius", "H_min", "H_+x", "H_-x", "H_+y", "active_set"]].copy()
    sub["x_held"] = (sub["H_+x"] > 0) & (sub["H_-x"] > 0)
    sub["stop_stop"] = sub["active_set"].astype(str) == "left_stop+right_stop"
    g = sub.groupby(keys, sort=True)
    agg = g.agg(n_immobilized=("radius", "size"), min_radius=("radius", "min"), max_radius=("radius", "max"), H_min_min=("H_min", "min"),
                **{"H_+x": ("H_+x", "median"), "H_-x": ("H_-x", "median"), "H_+y": ("H_+y", "median")}, x_held=("x_held", "mean"),
                n_stop_stop=("stop_stop", "sum"))
    every = df[keys].drop_duplicates().set_index(keys)
    t = every.join(agg, how="left").reset_index()
    t["n_immobilized"] = t["n_immobilized"].fillna(0).astype(int)
    t["n_stop_stop"] = t["n_stop_stop"].fillna(0).astype(int)
    t.insert(5, "immobilized_range", t["n_immobilized"] * float(radius_step))
    return t.sort_values(keys, ignore_index=True)


def best_pairs(table):
    """Per (base, rho): the widest pair (most radii immobilized; ties: the larger H_min_min), the
    firmest pair (largest H_min_min among pairs immobilizing at least half as many radii as the
    widest, so that a pair holding one radius hard does not win), and the study's two pairs."""
    import pandas as pd

    rows = []
    for (b, rho), g in table.groupby(["base", "rho"], sort=True):
        g = g.assign(h=g["H_min_min"].fillna(-1.0))
        wide = g.sort_values(["n_immobilized", "h"], ascending=False).iloc[0]
        enough = g[g["n_immobilized"] >= max(1, math.ceil(wide["n_immobilized"] / 2))]
        firm = enough.sort_values(["h", "n_immobilized"], ascending=False).iloc[0] if len(enough) else wide
        row = dict(base=b, rho=rho, widest_left=wide.stop_left, widest_right=wide.stop_right, widest_range=wide.immobilized_range,
                   widest_n=int(wide.n_immobilized), widest_H_min_min=wide.H_min_min, firmest_left=firm.stop_left, firmest_right=firm.stop_right,
                   firmest_range=firm.immobilized_range, firmest_H_min_min=firm.H_min_min)
        for left, right in STUDY_PAIRS:
            s = g[np.isclose(g.stop_left, left) & np.isclose(g.stop_right, right)]
            tag = f"study_{left:.2f}_{right:.2f}"
            row[f"{tag}_range"] = float(s.immobilized_range.iloc[0]) if len(s) else np.nan
            row[f"{tag}_H_min_min"] = float(s.H_min_min.iloc[0]) if len(s) else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def equal_vs_unequal(df) -> dict:
    """The study's claim, tested on every immobilized point of the map: equal stops (L = R)
    immobilize only in y, unequal ones in x and y. Per class: points, the fraction with
    H(+x) > 0, H(-x) > 0, H(+y) > 0 and both x directions, the medians of H, and the split by
    active set."""
    imm = df[df["outcome"].astype(str) == "immobilized"]
    eq = np.isclose(imm["stop_left"].to_numpy(), imm["stop_right"].to_numpy(), atol=1e-9)
    out = {}
    for name, mask in (("equal", eq), ("unequal", ~eq)):
        s = imm[mask]
        hx, hmx, hy = (s[k].to_numpy() for k in ("H_+x", "H_-x", "H_+y"))
        out[name] = dict(
            points=int(len(s)), frac_H_plus_x_pos=float(np.mean(hx > 0)) if len(s) else None, frac_H_minus_x_pos=float(np.mean(hmx > 0)) if len(s) else None,
            frac_H_plus_y_pos=float(np.mean(hy > 0)) if len(s) else None, frac_both_x_pos=float(np.mean((hx > 0) & (hmx > 0))) if len(s) else None,
            median_H_plus_x=float(np.median(hx)) if len(s) else None, median_H_minus_x=float(np.median(hmx)) if len(s) else None,
            median_H_plus_y=float(np.median(hy)) if len(s) else None, median_H_min=float(np.median(s["H_min"])) if len(s) else None,
            active_sets={str(k): int(v) for k, v in s["active_set"].astype(str).value_counts().items()},
        )
    return out


def study6(out: Path, grids=Grids(), chunk_size=CHUNK, progress=None):
    """Study 6: for b_r in ``grids.stop_bases`` and rho in the study's range, the stop pair
    (stop_left, stop_right) on the grid ``grids.stops`` x ``grids.stops`` (plus the study's pairs)
    that immobilizes the widest range of O_r in ``grids.radii``, and the firmest one."""
    from gripdesign.io.json import dumps

    import pandas as pd

    radii = parse_range(grids.radii, "radius")
    step = float(radii[1] - radii[0]) if radii.size > 1 else 0.0
    frames = []
    for b in grids.stop_bases:
        df = sweep(grids.radii, b, grids.rhos, stop_left=grids.stops, stop_right=grids.stops, chunk_size=chunk_size, progress=progress, exact_chunks=True)
        extra = [sweep(grids.radii, b, grids.rhos, stops=p, chunk_size=chunk_size, progress=progress, exact_chunks=True) for p in STUDY_PAIRS]
        frames.append(pd.concat([df, *extra], ignore_index=True).drop_duplicates(["radius", "base", "rho", "stop_left", "stop_right"]))
    df = pd.concat(frames, ignore_index=True)
    table = stop_pair_table(df, step)
    best = best_pairs(table)
    table.to_csv(out / "study6_stop_map.csv", index=False)
    best.to_csv(out / "study6_stop_pairs.csv", index=False)
    summary = dict(stops=grids.stops, radii=grids.radii, bases=list(grids.stop_bases), rhos=grids.rhos, points=int(len(df)),
                   claim=equal_vs_unequal(df), best=_best_summary(best))
    (out / "study6_summary.json").write_text(dumps(summary, indent=1))
    _study6_figure(out / "study6_stop_map.png", table, best, grids)
    files = [out / "study6_stop_map.png", out / "study6_stop_pairs.csv", out / "study6_stop_map.csv", out / "study6_summary.json"]
    return files, df


def _best_summary(best) -> dict:
    """Per base: the (rho, pair) of the widest range over the whole rho range, and the study pairs' best."""
    res = {}
    for b, g in best.groupby("base"):
        w = g.sort_values(["widest_range", "widest_H_min_min"], ascending=False).iloc[0]
        d = dict(rho=float(w.rho), left=float(w.widest_left), right=float(w.widest_right), range=float(w.widest_range),
                 H_min_min=None if not np.isfinite(w.widest_H_min_min) else float(w.widest_H_min_min))
        for left, right in STUDY_PAIRS:
            tag = f"study_{left:.2f}_{right:.2f}"
            k = g[f"{tag}_range"].to_numpy()
            i = int(np.nanargmax(k)) if np.any(np.isfinite(k)) else 0
            d[tag] = dict(rho=float(g.rho.iloc[i]), range=float(k[i]), same_rho_range=float(g[g.rho == w.rho][f"{tag}_range"].iloc[0]))
        res[f"{b:g}"] = d
    return res


def _study6_figure(path: Path, table, best, grids):
    plt = pyplot()
    bases = list(grids.stop_bases)
    fig, axes = plt.subplots(2, len(bases), figsize=(4.6 * len(bases), 8.6), dpi=130, squeeze=False)
    stops = parse_range(grids.stops, "stop")
    for k, b in enumerate(bases):
        g = best[best.base == b]
        ax = axes[0, k]
        ax.plot(g.rho, g.widest_range, "-o", ms=3, color=OKABE_ITO[5], label="widest pair of the map")
        for j, (left, right) in enumerate(STUDY_PAIRS):
            ax.plot(g.rho, g[f"study_{left:.2f}_{right:.2f}_range"], "--s", ms=3, color=OKABE_ITO[[6, 3][j]], label=f"study pair {left:.2f}/{right:.2f}")
        ax.set_xlabel(r"torque ratio $\rho$")
        ax.set_ylabel("immobilized range of $O_r$ [$r_1$]")
        ax.set_title(f"$b_r$ = {b:g}: widest immobilized range", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        top = g.sort_values(["widest_range", "widest_H_min_min"], ascending=False).iloc[0]
        ax2 = axes[1, k]
        sub = table[(table.base == b) & np.isclose(table.rho, top.rho) & np.isin(table.stop_left, stops) & np.isin(table.stop_right, stops)]
        m = sub.pivot(index="stop_right", columns="stop_left", values="immobilized_range").reindex(index=stops, columns=stops).to_numpy()
        mesh = ax2.pcolormesh(stops, stops, m, cmap="viridis", shading="nearest")
        fig.colorbar(mesh, ax=ax2, label="immobilized range [$r_1$]")
        ax2.plot(top.widest_left, top.widest_right, "*", ms=14, color=OKABE_ITO[4], mec="k", label=f"widest {top.widest_left:.2f}/{top.widest_right:.2f}")
        ax2.plot(top.firmest_left, top.firmest_right, "D", ms=7, color=OKABE_ITO[7], mec="k", label=f"firmest {top.firmest_left:.2f}/{top.firmest_right:.2f}")
        for j, (left, right) in enumerate(STUDY_PAIRS):
            ax2.plot(left, right, "o", ms=8, mfc="none", mec=OKABE_ITO[[6, 3][j]], mew=2, label=f"study {left:.2f}/{right:.2f}")
        ax2.plot(stops, stops, ":", color="w", lw=0.8)
        ax2.set_xlabel("stop_left [rad]")
        ax2.set_ylabel("stop_right [rad]")
        ax2.set_title(f"$b_r$ = {b:g}, $\\rho$ = {top.rho:g} (its widest): range per pair", fontsize=9)
        ax2.legend(fontsize=6, loc="upper left")
    fig.suptitle(f"Study 6: stop pairs, $O_r$ in {grids.radii}, stops {grids.stops} rad (dotted: equal stops)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


#: Every study :func:`reproduce` can run (``studies=`` picks some).
STUDIES = (1, 2, 3, 4, 5, 6, 7, 8)
#: The studies run when none are named (``gripdesign reproduce`` without ``--studies``): all six.
#: Study 6 on its default grid (200,736 points) adds 35 s of wall time and 18 s of CPU after
#: studies 1-5 on the 2-core machine under a load average of 6.7 (it reuses their kernel).
#: Study 7 (the safe closing speed, MuJoCo closings: ``gripdesign.studies.dynamic``) runs only when asked for,
#: as does study 8 (what friction changes: ``gripdesign.studies.friction``, the friction model at four mu).
DEFAULT_STUDIES = (1, 2, 3, 4, 5, 6)


def parse_studies(spec) -> tuple:
    """``"1-5"``, ``"1,3,6"`` or a sequence of integers -> sorted study numbers; ValueError naming ``studies``."""
    if isinstance(spec, str):
        items = []
        try:
            for part in spec.split(","):
                lo, _, hi = part.strip().partition("-")
                items += list(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise ValueError(f"invalid --studies: expected numbers 1-8 such as 1-5 or 1,3,6 (got {spec!r})") from None
    else:
        items = [int(k) for k in spec]
    if not items or any(k not in STUDIES for k in items):
        raise ValueError(f"invalid --studies: each study must be one of 1-8 (got {spec!r})")
    return tuple(sorted(set(items)))


def reproduce(out_dir, grids: Grids = Grids(), chunk_size=CHUNK, progress=None, log=print, studies=DEFAULT_STUDIES):
    """Run the studies ``studies`` (default :data:`DEFAULT_STUDIES`) on ``grids`` and write their PNG and CSV files into ``out_dir``; returns the paths."""
    studies = parse_studies(studies)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in studies:
        t = time.perf_counter()
        if k == 5:
            files, _ = study5(out, chunk_size)
        elif k == 7:
            from gripdesign.studies.dynamic import study7

            files, _ = study7(out, grids)
        elif k == 8:
            from gripdesign.studies.friction import study8

            files, _ = study8(out)
        else:
            fn = {1: study1, 2: study2, 3: study3, 4: study4, 6: study6}[k]
            files, _ = fn(out, grids, chunk_size=chunk_size, progress=progress)
        paths += files
        log(f"study {k}: {time.perf_counter() - t:6.1f} s -> " + ", ".join(str(f) for f in files))
    return paths
