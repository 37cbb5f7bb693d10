"""Study 8: what friction changes for a designer (docs/findings.md, "What friction changes").

The friction model (docs/friction.md) on a (radius, b_r, rho) grid at several friction
coefficients mu (mu_palm = mu), without stops and with stops 0.40/0.35:

- the map of max O_r (the largest radius held, any outcome but failed) over (rho, b_r) per mu;
- against mu = 0 (the complete model: the friction model at mu = 0 is it, docs/friction.md):
  the points friction turns from failed into held (*gained*), from held into failed (*lost*),
  and held in both with another contact set (*changed*), with drawn examples;
- the best rho for grasp range (the number of radii held times the radius step) per b_r and mu;
- the holding force with friction H_min of the points the complete model immobilizes (stops),
  against mu;
- the pad a hand needs (:func:`gripdesign.drivers.pad.pad_map`): the smallest mu holding every
  radius of ``pad_radii``, over (rho, b_r).

:func:`friction_study` computes it all and returns a JSON-ready summary (``points``: the grid's
frames, ``checkpoint``: a folder where each (stops, mu) frame is kept and reused).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from gripdesign.codes import COMPLETE_OUTCOMES, Outcome, contact_mode
from gripdesign.design import Design
from gripdesign.drivers.pad import PAD_STATUSES, pad_map
from gripdesign.io.ranges import parse_range
from gripdesign.models import FRICTION
from gripdesign.models.complete.constraints import link_segments
from gripdesign.plots import OKABE_ITO, pyplot


class FrictionGrids(NamedTuple):
    """The grids of study 8: radii, b_r, rho (start:stop:step), the friction coefficients, the stop
    settings (None: no stops) and the radius range of the smallest-mu map."""

    radii: str = "4:12:0.5"
    bases: str = "2:14:2"
    rhos: str = "0.5:2.0:0.25"
    mus: tuple = (0.0, 0.25, 0.5, 1.0)
    stops: tuple = (None, (0.40, 0.35))
    pad_radii: tuple = (8.0, 10.0, 12.0)


#: The study's own (radius, b_r, rho) grid (docs/model.md section 1): 8528 points per (stops, mu).
STUDY_GRIDS = FrictionGrids(radii="4:12:0.2", bases="2:14:1", rhos="0.5:2.0:0.1")
#: A small grid for a quick check (16 points per (stops, mu): one compiled batch of 16).
QUICK_GRIDS = FrictionGrids(radii="6:12:2", bases="4:12:8", rhos="0.8:1.6:0.8", mus=(0.0, 0.5), pad_radii=(10.0, 12.0))


def stops_name(stops) -> str:
    """``"none"`` or ``"0.40/0.35"``."""
    return "none" if stops is None else f"{stops[0]:.2f}/{stops[1]:.2f}"


def _design(base, rho, mu, stops):
    left, right = (None, None) if stops is None else stops
    return Design(base=base, rho=rho, mu=mu, stop_left=left, stop_right=right)


def friction_points(grids: FrictionGrids, stops, mu):
    """The friction model on the grid ``grids`` at ``mu`` with ``stops``: a DataFrame of radius, base,
    rho, outcome (name), held, contact_mode, immobilized, H_min (frictionless, T) and Hf_min (with friction, T)."""
    import pandas as pd

    r, b, p = np.meshgrid(parse_range(grids.radii, "radius"), parse_range(grids.bases, "base"), parse_range(grids.rhos, "rho"), indexing="ij")
    r, b, p = r.ravel(), b.ravel(), p.ravel()
    a = FRICTION.analyze(_design(b, p, float(mu), stops), r)
    out = np.asarray(a.outcome)
    active, ends = np.asarray(a.active), np.asarray(a.ends)
    held = out != Outcome.FAILED
    modes = [contact_mode(active[i], ends[i]) if held[i] else "" for i in range(r.size)]
    return pd.DataFrame(dict(radius=r, base=b, rho=p, outcome=np.asarray(COMPLETE_OUTCOMES)[out], held=held, contact_mode=modes,
                             immobilized=np.asarray(a.immobilized), H_min=np.asarray(a.holding_force)[:, 3], Hf_min=np.asarray(a.friction_holding)[:, 4]))


def _grid_tag(grids) -> str:
    return hashlib.sha256(repr(tuple(grids[:3])).encode()).hexdigest()[:8]


def all_points(grids: FrictionGrids, checkpoint=None, log=None) -> dict:
    """{(stops name, mu): :func:`friction_points` frame} for every stop setting and mu; a frame found
    in ``checkpoint`` (a folder, parquet files) is read, a new one written there."""
    import pandas as pd

    frames = {}
    for stops in grids.stops:
        for mu in grids.mus:
            key = (stops_name(stops), float(mu))
            path = None if checkpoint is None else Path(checkpoint) / f"{key[0].replace('/', '-')}_mu{mu:g}_{_grid_tag(grids)}.parquet"
            if path is not None and path.exists():
                frames[key] = pd.read_parquet(path)
                continue
            frames[key] = friction_points(grids, stops, mu)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                frames[key].to_parquet(path)
            if log is not None:
                log(f"stops {key[0]}, mu {mu:g}: {len(frames[key])} points, {int(frames[key].held.sum())} held")
    return frames


def max_radius_map(df, bases, rhos):
    """(n_base, n_rho) arrays: the largest held radius (NaN: none) and the number of held radii."""
    held = df[df.held]
    top = held.groupby(["base", "rho"]).radius.max()
    count = df.groupby(["base", "rho"]).held.sum()
    idx = [(b, p) for b in bases for p in rhos]
    shape = (len(bases), len(rhos))
    return (np.array([top.get(k, np.nan) for k in idx], float).reshape(shape),
            np.array([count.get(k, 0) for k in idx], int).reshape(shape))


def gained_lost(base_df, df) -> dict:
    """Against the frictionless frame ``base_df``: counts of gained (failed -> held), lost (held ->
    failed) and changed (held in both, another contact set) points, and up to eight of each, the largest radii first (radius, base, rho, modes)."""
    keys = ["radius", "base", "rho"]
    m = base_df[keys + ["held", "contact_mode"]].merge(df[keys + ["held", "contact_mode"]], on=keys, suffixes=("_0", "_mu"))
    kinds = {"gained": ~m.held_0 & m.held_mu, "lost": m.held_0 & ~m.held_mu,
             "changed": m.held_0 & m.held_mu & (m.contact_mode_0 != m.contact_mode_mu)}
    out = {k: int(v.sum()) for k, v in kinds.items()}
    out["held_frictionless"], out["held"], out["points"] = int(m.held_0.sum()), int(m.held_mu.sum()), int(len(m))
    out["examples"] = {k: [dict(radius=float(s.radius), base=float(s.base), rho=float(s.rho), mode_0=s.contact_mode_0, mode_mu=s.contact_mode_mu)
                           for s in m[v].sort_values("radius", ascending=False, kind="stable").head(8).itertuples()] for k, v in kinds.items()}
    return out


def fingers_overlap(theta, base, thickness=0.5) -> bool:
    """Whether a link of the left finger comes closer than 2 t to one of the right finger's (they
    interpenetrate: the friction model has no finger-finger contact), at the angles ``theta`` (4,)."""
    s, e = (np.asarray(v) for v in link_segments(np.concatenate([np.asarray(theta, float), np.zeros(2)]), Design(base=float(base))))
    u = np.linspace(0.0, 1.0, 101)[:, None]
    gap = min(np.min(np.linalg.norm((s[j] + u * (e[j] - s[j]))[:, None] - (s[k] + u * (e[k] - s[k]))[None], axis=2)) for j in (0, 1) for k in (2, 3))
    return bool(gap < 2 * thickness)


def count_overlapping(points, stops, mu) -> int:
    """How many of the grid points ``points`` (a frame with radius, base, rho) the friction model at
    ``mu`` holds with the two fingers overlapping (:func:`fingers_overlap`); one batch."""
    if not len(points):
        return 0
    a = FRICTION.analyze(_design(points.base.to_numpy(), points.rho.to_numpy(), float(mu), stops), points.radius.to_numpy())
    th, out = np.asarray(a.theta), np.asarray(a.outcome)
    return int(sum(out[i] != Outcome.FAILED and fingers_overlap(th[i], points.base.iloc[i]) for i in range(len(points))))


def best_rho(counts, bases, rhos, step) -> list:
    """Per b_r: the rho of the longest grasp range (held radii x ``step``) and the range; ties give
    the smallest and largest tied rho. ``counts``: (n_base, n_rho) held radii."""
    rows = []
    for i, b in enumerate(bases):
        top = counts[i].max()
        tied = np.asarray(rhos)[counts[i] == top]
        rows.append(dict(base=float(b), range=float(top * step), rho_lo=float(tied.min()), rho_hi=float(tied.max())) if top > 0
                    else dict(base=float(b), range=0.0, rho_lo=None, rho_hi=None))
    return rows


def holding_against_mu(frames: dict, stops_key: str, mus) -> dict:
    """H_min with friction, against mu, at the points the complete model (mu = 0) immobilizes with
    ``stops_key``: per mu the points still held, those with Hf_min > 0, and Hf_min's quartiles (T)."""
    base = frames[(stops_key, 0.0)]
    imm = base.immobilized.to_numpy()
    out = dict(points=int(imm.sum()), H_min_median=float(np.median(base.H_min[imm])) if imm.any() else None, per_mu=[])
    for mu in mus:
        df = frames[(stops_key, float(mu))]
        h = df.Hf_min.to_numpy()[imm]
        held = df.held.to_numpy()[imm]
        q = np.quantile(h[held], [0.25, 0.5, 0.75]) if held.any() else [None] * 3
        out["per_mu"].append(dict(mu=float(mu), held=int(held.sum()), firm=int(np.sum(held & (h > 0))),
                                  Hf_min_q25=q[0], Hf_min_median=q[1], Hf_min_q75=q[2]))
    return out


def friction_study(grids: FrictionGrids = FrictionGrids(), checkpoint=None, log=None, pad=True):
    """Study 8's numbers (module docstring): (summary dict, frames, the smallest-mu map DataFrame or None)."""
    import pandas as pd

    frames = all_points(grids, checkpoint, log)
    bases, rhos = parse_range(grids.bases, "base"), parse_range(grids.rhos, "rho")
    radii = parse_range(grids.radii, "radius")
    step = float(radii[1] - radii[0]) if radii.size > 1 else 0.0
    summary = dict(grids=dict(radii=grids.radii, bases=grids.bases, rhos=grids.rhos, mus=list(grids.mus), stops=[stops_name(s) for s in grids.stops],
                              pad_radii=list(grids.pad_radii), points=int(radii.size * bases.size * rhos.size)), settings={})
    for stops in grids.stops:
        sk = stops_name(stops)
        res = dict(max_radius={}, counts={}, best_rho={})
        for mu in grids.mus:
            top, n = max_radius_map(frames[(sk, float(mu))], bases, rhos)
            res["max_radius"][f"{mu:g}"] = [[None if not np.isfinite(v) else float(v) for v in row] for row in top]
            res["best_rho"][f"{mu:g}"] = best_rho(n, bases, rhos, step)
            if mu != 0:
                c = res["counts"][f"{mu:g}"] = gained_lost(frames[(sk, 0.0)], frames[(sk, float(mu))])
                f0, f1 = frames[(sk, 0.0)], frames[(sk, float(mu))]
                c["gained_overlapping"] = count_overlapping(f1[~f0.held.to_numpy() & f1.held.to_numpy()], stops, mu)
                c["lost_overlapping"] = count_overlapping(f0[f0.held.to_numpy() & ~f1.held.to_numpy()], stops, 0.0)  # in the mu = 0 grasp
        if stops is not None:
            res["holding"] = holding_against_mu(frames, sk, grids.mus)
        summary["settings"][sk] = res
    table = None
    if pad:
        path = None if checkpoint is None else Path(checkpoint) / f"pad_{_grid_tag(grids)}_{'-'.join(f'{r:g}' for r in grids.pad_radii)}.parquet"
        table = pd.read_parquet(path) if path is not None and path.exists() else pad_map(list(grids.pad_radii), bases, rhos)
        if path is not None:
            table.to_parquet(path)
        summary["pad_map"] = dict(radii=list(grids.pad_radii), mu=[[None if not np.isfinite(v) else float(v) for v in row]
                                                                  for row in table.mu.to_numpy().reshape(bases.size, rhos.size)],
                                  status={s: int((table.status == s).sum()) for s in PAD_STATUSES})
    return summary, frames, table


def _panel(ax, rhos, bases, m, title):
    mesh = ax.pcolormesh(rhos, bases, np.ma.masked_invalid(np.asarray(m, float)), cmap="viridis", shading="nearest", vmin=4, vmax=12)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(r"$\rho$")
    ax.set_ylabel("$b_r$ [$r_1$]")
    return mesh


def draw_friction_grasp(ax, design: Design, radius, a, title=""):
    """The rest state of one friction result ``a`` (unbatched): links, disc, and the contact forces on
    the disc (normal and tangential, drawn apart), to scale in r1. A failed grasp: the title says so."""
    import matplotlib.patches as mpatches

    ax.axhline(0, color="#777777", lw=2)
    if int(a.outcome) == Outcome.FAILED:
        ax.text(0.5, 0.5, "failed", transform=ax.transAxes, ha="center")
    else:
        q = np.concatenate([np.asarray(a.theta), np.asarray(a.position)])
        s, e = (np.asarray(v) for v in link_segments(q, design))
        for k in range(4):
            ax.plot([s[k, 0], e[k, 0]], [s[k, 1], e[k, 1]], "-", color=OKABE_ITO[2 if k < 2 else 1], lw=3, solid_capstyle="round")
        p = q[4:6]
        ax.add_patch(mpatches.Circle(p, radius, facecolor="#f4f4f4", edgecolor="k", lw=1))
        fn, ft = np.nan_to_num(np.asarray(a.normal_forces)), np.nan_to_num(np.asarray(a.tangential_forces))
        scale = 0.6 * radius / max(np.max(np.hypot(fn, ft)), 1e-12)
        for k in range(5):
            if fn[k] <= 0:
                continue
            if k < 4:
                d = e[k] - s[k]
                t = np.clip((p - s[k]) @ d / (d @ d), 0, 1)
                n = (p - s[k] - t * d) / np.linalg.norm(p - s[k] - t * d)
            else:
                n = np.array([0.0, 1.0])
            c = p - radius * n
            tan = np.array([-n[1], n[0]])
            ax.annotate("", xy=c + scale * fn[k] * n, xytext=c, arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[6], lw=1.4))
            if abs(ft[k]) > 1e-9:
                ax.annotate("", xy=c + scale * ft[k] * tan, xytext=c, arrowprops=dict(arrowstyle="-|>", color="k", lw=1.2))
    span = float(design.base) / 2 + float(design.l1) + float(design.l2)
    ax.set_xlim(-span - 1, span + 1)
    ax.set_ylim(-1.5, max(span, 2 * radius + 4))
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=8)
    return ax


def write_figures(out: Path, grids: FrictionGrids, summary: dict, table=None) -> list:
    """friction_max_radius.png, friction_trends.png, friction_examples.png (and friction_pad_map.png with ``table``) under ``out``."""
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bases, rhos = parse_range(grids.bases, "base"), parse_range(grids.rhos, "rho")
    names = [stops_name(s) for s in grids.stops]
    fig, axes = plt.subplots(len(names), len(grids.mus), figsize=(3.4 * len(grids.mus), 3.0 * len(names)), dpi=120, squeeze=False, layout="constrained")
    for i, sk in enumerate(names):
        for j, mu in enumerate(grids.mus):
            mesh = _panel(axes[i, j], rhos, bases, summary["settings"][sk]["max_radius"][f"{mu:g}"], f"stops {sk}, $\\mu$ = {mu:g}")
    fig.colorbar(mesh, ax=axes, label="max $O_r$ held [$r_1$]")
    fig.suptitle(f"Study 8: largest disc held with friction ($O_r$ {grids.radii})", fontsize=10)
    files = [out / "friction_max_radius.png"]
    fig.savefig(files[-1])
    plt.close(fig)
    files.append(_trends_figure(out / "friction_trends.png", grids, summary))
    files.append(_examples_figure(out / "friction_examples.png", grids, summary))
    if table is not None:
        fig, ax = plt.subplots(figsize=(5.5, 4.2), dpi=120, layout="constrained")
        m = table.mu.to_numpy().reshape(bases.size, rhos.size)
        mesh = ax.pcolormesh(rhos, bases, np.ma.masked_invalid(m), cmap="magma_r", shading="nearest", vmin=0)
        fig.colorbar(mesh, ax=ax, label="smallest $\\mu$ holding every radius")
        ax.set_title(f"the pad a hand needs: $O_r$ in {', '.join(f'{r:g}' for r in grids.pad_radii)} (white: not by $\\mu$ = 2)", fontsize=9)
        ax.set_xlabel(r"$\rho$")
        ax.set_ylabel("$b_r$ [$r_1$]")
        files.append(out / "friction_pad_map.png")
        fig.savefig(files[-1])
        plt.close(fig)
    return files


def _trends_figure(path, grids, summary):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=120, layout="constrained")
    res = summary["settings"][stops_name(grids.stops[0])]["best_rho"]
    bases = [row["base"] for row in res[f"{grids.mus[0]:g}"]]
    for k, b in enumerate(bases):
        lo = [res[f"{mu:g}"][k]["rho_lo"] for mu in grids.mus]
        hi = [res[f"{mu:g}"][k]["rho_hi"] for mu in grids.mus]
        mu = np.asarray(grids.mus, float) + 0.01 * (k - len(bases) / 2)
        axes[0].errorbar(mu, [np.nan if a is None else 0.5 * (a + c) for a, c in zip(lo, hi)],
                         yerr=[[0 if a is None else 0.5 * (c - a) for a, c in zip(lo, hi)]] * 2, fmt="-o", ms=3, capsize=2, label=f"$b_r$ = {b:g}")
    axes[0].set_xlabel(r"$\mu$")
    axes[0].set_ylabel(r"best $\rho$ for grasp range (bars: ties)")
    axes[0].legend(fontsize=7, ncol=2)
    hold = [summary["settings"][stops_name(s)].get("holding") for s in grids.stops if s is not None]
    if hold:
        per = hold[0]["per_mu"]
        mus = [r["mu"] for r in per]
        axes[1].plot(mus, [r["Hf_min_median"] for r in per], "-o", label="median")
        axes[1].fill_between(mus, [r["Hf_min_q25"] or 0 for r in per], [r["Hf_min_q75"] or 0 for r in per], alpha=0.3, label="quartiles")
        axes[1].set_xlabel(r"$\mu$")
        axes[1].set_ylabel("$H_{min}$ with friction [T]")
        axes[1].set_title(f"the {hold[0]['points']} points immobilized at $\\mu$ = 0 (stops {stops_name(grids.stops[-1])})", fontsize=9)
        axes[1].legend(fontsize=7)
    fig.savefig(path)
    plt.close(fig)
    return path


def example_picks(grids, summary) -> list:
    """(kind, stops, mu, example) of a gained and a lost point: the first stop setting (in ``grids.stops``
    order) and the largest mu that has one; 'changed' stands in for a kind with none anywhere."""
    picks = []
    for kind in ("gained", "lost"):
        for k in (kind, "changed"):
            found = [(k, stops, mu, e) for stops in grids.stops for mu in sorted(grids.mus, reverse=True) if mu != 0
                     for e in summary["settings"][stops_name(stops)]["counts"][f"{mu:g}"]["examples"][k] if not _drawn_overlap(e, stops, mu)]
            if found:
                picks.append(found[0])
                break
    return picks


def _drawn_overlap(e, stops, mu) -> bool:
    """Whether example ``e`` is held at mu = 0 or at ``mu`` with the fingers overlapping (not drawn)."""
    for m in (0.0, float(mu)):
        a = FRICTION.analyze(_design(e["base"], e["rho"], m, stops), e["radius"])
        if int(a.outcome) != Outcome.FAILED and fingers_overlap(np.asarray(a.theta), e["base"]):
            return True
    return False


def _examples_figure(path, grids, summary):
    """:func:`example_picks`, each drawn at mu = 0 and at its mu."""
    plt = pyplot()
    picks = example_picks(grids, summary)
    fig, axes = plt.subplots(max(len(picks), 1), 2, figsize=(9, 4.2 * max(len(picks), 1)), dpi=110, squeeze=False, layout="constrained")
    for i, (kind, stops, mu, e) in enumerate(picks):
        for j, m in enumerate((0.0, float(mu))):
            d = _design(e["base"], e["rho"], m, stops)
            a = FRICTION.analyze(d, e["radius"])
            name = COMPLETE_OUTCOMES[int(a.outcome)]
            draw_friction_grasp(axes[i, j], d, e["radius"], a, f"{kind}: $O_r$ = {e['radius']:g}, $b_r$ = {e['base']:g}, $\\rho$ = {e['rho']:g}, "
                                f"stops {stops_name(stops)}, $\\mu$ = {m:g}: {name}")
    fig.suptitle("red: normal forces on the disc, black: tangential (friction) forces", fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path


def study8(out: Path, grids: FrictionGrids = FrictionGrids(), checkpoint=None, log=None):
    """Study 8 for ``reproduce``: the figures of :func:`write_figures`, ``study8_friction.json`` (the
    summary) and ``study8_friction_points.csv`` (every grid point at every mu and stop setting)."""
    import pandas as pd

    from gripdesign.io.json import dumps

    out = Path(out)
    summary, frames, table = friction_study(grids, checkpoint=checkpoint, log=log)
    files = write_figures(out, grids, summary, table)
    (out / "study8_friction.json").write_text(dumps(summary, indent=1))
    rows = pd.concat([df.assign(stops=k[0], mu=k[1]) for k, df in frames.items()], ignore_index=True)
    rows.to_csv(out / "study8_friction_points.csv", index=False)
    return files + [out / "study8_friction.json", out / "study8_friction_points.csv"], rows
