"""Figures: drawings of the hand at equilibrium and the study's maps (matplotlib, imported here only)."""

from __future__ import annotations

import numpy as np

from gripdesign.design import Design, normalize
from gripdesign.codes import ACTIVE_SET_NAMES, OUTCOMES
from gripdesign.geometry import hand_geometry

# Okabe-Ito: distinguishable with the common colour-vision deficiencies
OKABE_ITO = ("#000000", "#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7")

#: ``gid`` of the force labels of a drawing: :func:`separate_labels` moves them apart.
FORCE_LABEL = "force label"


def _capsule(ax, a, b, radius, **kw):
    import matplotlib.patches as mpatches

    a, b = np.asarray(a), np.asarray(b)
    d = b - a
    length = np.hypot(*d)
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    angles = np.linspace(0, np.pi, 16)
    cap_b = [b + radius * (np.cos(t) * (-n) + np.sin(t) * u) for t in angles]
    cap_a = [a + radius * (np.cos(t) * n + np.sin(t) * (-u)) for t in angles]
    ax.add_patch(mpatches.Polygon(np.asarray(cap_b + cap_a), closed=True, **kw))


def draw_grasp(ax, design: Design, radius, result=None, *, title=None, force_scale=None):
    """Draw the hand, the disc and the contact forces of ``result`` (an unbatched Analysis) to scale.

    Links are drawn as capsules of half-width t around their axes; arrows are the real
    contact forces on the disc (and the palm reaction), scaled to a common length. Two force
    labels of close contacts can meet: call :func:`separate_labels` on the figure once its
    layout is final.
    """
    import matplotlib.patches as mpatches

    from gripdesign.models.study.analysis import analyze

    if result is None:
        result = analyze(design, radius)
    d = normalize(design)
    t = float(d.thickness)
    outcome = OUTCOMES[int(result.outcome)]
    half = float(d.base) / 2
    span = half + float(d.l1) + float(d.l2)
    ax.add_patch(mpatches.Rectangle((-span, -1.2), 2 * span, 1.2, facecolor="#dddddd", edgecolor="#555555", hatch="//", lw=0.8))
    if outcome == "failed":
        ax.text(0, radius + 2, "no stable grasp\n(four-contact model)", ha="center", va="center", fontsize=10)
        ax.add_patch(mpatches.Circle((0, radius + 10), radius, fill=False, ls="--", ec=OKABE_ITO[5]))
        for j in (-half, half):
            ax.plot([j], [0], "o", color="k", ms=5)
    else:
        p = np.asarray(result.position, dtype=float)
        geom = hand_geometry(result.position, d, radius)
        joints = np.asarray(geom.joint)
        tips = np.asarray(geom.tip)
        segments = [(joints[0], joints[1]), (joints[1], tips[0]), (joints[2], joints[3]), (joints[3], tips[1])]
        for k, (a, b) in enumerate(segments):
            _capsule(ax, a, b, max(t, 0.05), facecolor=OKABE_ITO[2] if k < 2 else OKABE_ITO[1], edgecolor="k", lw=0.8, alpha=0.9)
        ax.plot(joints[:, 0], joints[:, 1], "o", color="k", ms=4, zorder=5)
        ax.add_patch(mpatches.Circle(p, radius, facecolor="#f4f4f4", edgecolor="k", lw=1.2, zorder=3))
        ax.plot(*p, "+", color="k", ms=8, zorder=4)
        # stops: a short line at theta_lim from each proximal joint
        for stop, j, sgn in ((d.stop_left, joints[0], -1.0), (d.stop_right, joints[2], 1.0)):
            if np.isfinite(float(stop)):
                th = float(stop)
                e = j + 3.0 * np.array([sgn * np.cos(th), np.sin(th)])
                ax.plot([j[0], e[0]], [j[1], e[1]], color=OKABE_ITO[6], lw=2.5, zorder=2)
        normals = np.asarray(geom.normal)
        forces = np.asarray(result.contact_forces, dtype=float)
        palm = float(result.palm_force)
        fmax = max(np.max(np.abs(forces)), abs(palm), 1e-12)
        scale = force_scale if force_scale is not None else 0.35 * radius / fmax
        for k in range(4):
            contact = p - radius * normals[k]
            vec = forces[k] * normals[k] * scale
            ax.annotate("", xy=contact + vec, xytext=contact, arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[6], lw=1.6), zorder=6)
            ax.text(*(contact + vec * 1.1), f"{forces[k]:.3f}", fontsize=7, color=OKABE_ITO[6], ha="center", va="center", zorder=7, gid=FORCE_LABEL)
        if palm > 0:
            base_pt = np.array([p[0], 0.0])
            ax.annotate("", xy=base_pt + np.array([0, palm * scale]), xytext=base_pt, arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[3], lw=1.6), zorder=6)
            ax.text(p[0] + 0.6, palm * scale * 0.5, f"palm {palm:.3f}", fontsize=7, color=OKABE_ITO[3], gid=FORCE_LABEL)
    stops = "" if not np.isfinite(float(d.stop_left)) else f", stops {float(d.stop_left):.2f}/{float(d.stop_right):.2f}"
    active = ""
    if int(result.selected) >= 0:
        active = f" ({ACTIVE_SET_NAMES[int(result.equilibria.active_set[int(result.selected)])]})"
    ax.set_title(title or f"{outcome}{active}\n$O_r$={radius:g}, $b_r$={float(d.base):g}, $\\rho$={float(d.rho):g}{stops}", fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlim(-span - 1, span + 1)
    top = 2 * radius + 14
    if outcome != "failed":
        top = max(float(np.max(tips[:, 1])), float(np.max(joints[:, 1])), p[1] + radius) + 2
    ax.set_ylim(-1.5, top)
    ax.set_xlabel("x [$r_1$]")
    ax.set_ylabel("y [$r_1$]")
    return ax


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (figures written to files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_figure(design: Design, radius, path, result=None):
    """One drawing to ``path`` (PNG)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 6), dpi=150)
    draw_grasp(ax, design, radius, result)
    ax.text(0.01, 0.01, "arrows: real contact forces on the disc (units of T)", transform=ax.transAxes, fontsize=7, color="#444444")
    fig.tight_layout()
    separate_labels(fig)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_acquisition(design: Design, radius, region: dict, out=None, ax=None, title=None):
    """Map of the acquisition region (matplotlib): each start coloured by the contact mode it ends in."""
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6, 5))
    modes = region["mode"]
    held = region["held"]
    valid = region["outcome"] >= 0
    names = sorted({m for m in modes.ravel() if m})
    code = np.full(modes.shape, np.nan)
    code[valid & ~held] = 0
    for k, name in enumerate(names):
        code[(modes == name) & held] = k + 1
    colours = ["#bbbbbb"] + [OKABE_ITO[(k + 1) % len(OKABE_ITO)] for k in range(len(names))]
    xs, ys = region["xs"], region["ys"]
    ax.pcolormesh(xs, ys, np.ma.masked_invalid(code), cmap=ListedColormap(colours), vmin=-0.5, vmax=len(names) + 0.5, shading="nearest")
    from matplotlib.patches import Patch

    handles = [Patch(color=colours[0], label="not held")] + [Patch(color=colours[k + 1], label=n) for k, n in enumerate(names)]
    d = normalize(design)
    half = float(d.base) / 2
    ax.plot([-half, half], [0, 0], "k-", lw=3)
    ax.set_xlabel("start x0 [r1]")
    ax.set_ylabel("start y0 [r1]")
    ax.set_aspect("equal")
    ax.legend(handles=handles, fontsize=7, loc="upper right")
    ax.set_title(title or f"acquisition region: O_r = {float(radius):g}, b_r = {float(d.base):g}, rho = {float(d.rho):g}")
    if own:
        fig.tight_layout()
        if out is not None:
            fig.savefig(out, dpi=120)
        plt.close(fig)
    return ax


def _hand(ax, d: Design, q, touching):
    """Draw the palm, the four links at the angles q[:4] (a link not ``touching`` pale), the
    joints and the stops; returns (the palm's half span, link starts (4, 2), link ends (4, 2))."""
    import matplotlib.patches as mpatches

    from gripdesign.models.complete.analysis import link_segments

    t = max(float(d.thickness), 0.05)
    span = float(d.base) / 2 + float(d.l1) + float(d.l2)
    ax.add_patch(mpatches.Rectangle((-span, -1.2), 2 * span, 1.2, facecolor="#dddddd", edgecolor="#555555", hatch="//", lw=0.8))
    starts, ends = (np.asarray(a, float) for a in link_segments(q, d))
    for k in range(4):
        color = OKABE_ITO[2] if k < 2 else OKABE_ITO[1]
        _capsule(ax, starts[k], ends[k], t, facecolor=color, edgecolor="k", lw=0.8, alpha=0.9 if touching[k] else 0.35)
    ax.plot(starts[[0, 1, 2, 3], 0], starts[[0, 1, 2, 3], 1], "o", color="k", ms=4, zorder=5)
    for stop, j, sgn in ((d.stop_left, starts[0], -1.0), (d.stop_right, starts[2], 1.0)):
        if np.isfinite(float(stop)):
            e = j + 3.0 * np.array([sgn * np.cos(float(stop)), np.sin(float(stop))])
            ax.plot([j[0], e[0]], [j[1], e[1]], color=OKABE_ITO[6], lw=2.5, zorder=2)
    return span, starts, ends


def draw_complete_grasp(ax, design: Design, radius, result, *, title=None, force_scale=None):
    """Draw a grasp of the complete model (an unbatched :class:`gripdesign.CompleteAnalysis`) to scale.

    The links where the closing left them (a link out of contact is drawn pale), the disc, and the
    multipliers as forces on the disc: each link's force along the normal from its closest point
    (a fingertip or knuckle contact included) and the palm's reaction, units of T. As for
    :func:`draw_grasp`, :func:`separate_labels` moves meeting force labels apart.
    """
    import matplotlib.patches as mpatches

    from gripdesign.models.complete.analysis import contact_mode, open_angles
    from gripdesign.codes import COMPLETE_OUTCOMES

    d = normalize(design)
    outcome = COMPLETE_OUTCOMES[int(result.outcome)]
    held = outcome != "failed"
    if held:
        p = np.asarray(result.position, dtype=float)
        q = np.concatenate([np.asarray(result.theta, float), p])
    else:  # the open pose, and the disc where the closing started
        p = np.asarray(result.start, dtype=float)
        q = np.concatenate([np.asarray(open_angles(d), float), p])
    active = np.asarray(result.active, bool)
    span, starts, ends = _hand(ax, d, q, held & active[:4])
    ax.add_patch(mpatches.Circle(p, radius, facecolor="#f4f4f4" if held else "none", edgecolor="k" if held else OKABE_ITO[5], ls="-" if held else "--", lw=1.2, zorder=3))
    if held:
        ax.plot(*p, "+", color="k", ms=8, zorder=4)
        forces = np.asarray(result.link_forces, float)
        palm = float(result.palm_force)
        fmax = max(float(np.max(np.abs(forces))), abs(palm), 1e-12)
        scale = force_scale if force_scale is not None else 0.35 * radius / fmax
        for k in np.flatnonzero(active[:4]):
            e = ends[k] - starts[k]
            s = np.clip((p - starts[k]) @ e / (e @ e), 0.0, 1.0)
            n = p - (starts[k] + s * e)
            n = n / np.linalg.norm(n)
            contact, vec = p - radius * n, forces[k] * n * scale
            ax.annotate("", xy=contact + vec, xytext=contact, arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[6], lw=1.6), zorder=6)
            ax.text(*(contact + vec * 1.1), f"{forces[k]:.3f}", fontsize=7, color=OKABE_ITO[6], ha="center", va="center", zorder=7, gid=FORCE_LABEL)
        if palm > 0:
            ax.annotate("", xy=(p[0], palm * scale), xytext=(p[0], 0.0), arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[3], lw=1.6), zorder=6)
            ax.text(p[0] + 0.6, palm * scale * 0.5, f"palm {palm:.3f}", fontsize=7, color=OKABE_ITO[3], gid=FORCE_LABEL)
    else:
        ax.text(0, radius + 2, "no stable grasp\n(complete model)", ha="center", va="center", fontsize=10)
    stops = "" if not np.isfinite(float(d.stop_left)) else f", stops {float(d.stop_left):.2f}/{float(d.stop_right):.2f}"
    mode = contact_mode(active, np.asarray(result.ends)) if held else ""
    imm = ", immobilized" if held and bool(result.immobilized) and outcome != "immobilized" else ""
    lines = [f"{outcome}{imm}", mode, f"$O_r$={radius:g}, $b_r$={float(d.base):g}, $\\rho$={float(d.rho):g}{stops}"]
    ax.set_title(title or "\n".join(line for line in lines if line), fontsize=8)  # no blank line where there is no contact mode
    ax.set_aspect("equal")
    ax.set_xlim(-span - 1, span + 1)
    top = max(float(np.max(ends[:, 1])), float(np.max(starts[:, 1])), p[1] + radius) + 2
    ax.set_ylim(-1.5, top)
    ax.set_xlabel("x [$r_1$]")
    ax.set_ylabel("y [$r_1$]")
    return ax


def draw_object(ax, obj, position, rotation=0.0, **kw):
    """Draw the shape ``obj`` (``gd.Box``, ``gd.Ellipse``, ``gd.Polygon``, ``gd.Disc``; sizes in r1)
    as it lies: its outline (:func:`gripdesign.object_outline`) at the pose (x, y, phi), i.e. each
    boundary point v of the object frame at p + R(phi) v, with a tick along the object's x axis
    from its origin p (where the rotation shows). Returns the outline's patch."""
    import matplotlib.patches as mpatches

    p = np.asarray(position, dtype=float)
    pts = outline_points(obj, [p[0], p[1], float(rotation)])
    style = dict(facecolor="#f4f4f4", edgecolor="k", lw=1.2, zorder=3) | kw
    patch = ax.add_patch(mpatches.Polygon(pts, closed=True, **style))
    reach = 0.5 * float(np.min(np.ptp(pts, axis=0)))  # half the object's smaller extent
    tip = p + reach * np.array([np.cos(float(rotation)), np.sin(float(rotation))])
    ax.plot([p[0], tip[0]], [p[1], tip[1]], "-", color=style["edgecolor"], lw=0.8, zorder=4)
    ax.plot(*p, "+", color=style["edgecolor"], ms=8, zorder=4)
    return patch


def draw_shape_grasp(ax, design: Design, obj, result, *, title=None, force_scale=None):
    """Draw a shape's grasp of the complete model (an unbatched ``gd.ShapeAnalysis``) to scale.

    The links at ``result.theta`` (a link without an active contact row pale), the object as it
    lies (:func:`draw_object` at ``position``, ``rotation``), and each touching link's total force
    (units of T) as an arrow into the object at the link's contact point, along the contact normal
    (``gd.capsule_contact``), with the palm's reaction below. Not held: the open fingers and the
    object at its start pose, dashed. :func:`separate_labels` moves meeting force labels apart.
    """
    from gripdesign.codes import COMPLETE_OUTCOMES
    from gripdesign.models.complete.analysis import open_angles
    from gripdesign.objects.distance import capsule_contact, palm_contact

    d = normalize(design)
    outcome = COMPLETE_OUTCOMES[int(result.outcome)]
    held = outcome != "failed"
    pose = np.asarray([*result.position, result.rotation] if held else result.start, dtype=float)
    theta = np.asarray(result.theta if held else open_angles(d), dtype=float)
    touching = held & (np.asarray(result.features)[:4] > 0)
    span, starts, ends = _hand(ax, d, np.concatenate([theta, pose]), touching)
    if held:
        draw_object(ax, obj, pose[:2], pose[2])
        forces, palm = np.asarray(result.link_forces, float), float(result.palm_force)
        size = 0.5 * float(np.min(np.ptp(outline_points(obj), axis=0)))
        scale = force_scale if force_scale is not None else 0.7 * size / max(float(np.max(np.abs(forces))), abs(palm), 1e-12)
        for k in np.flatnonzero(touching):
            c = capsule_contact(obj, pose, starts[k], ends[k], float(d.thickness))
            at, vec = np.asarray(c.point_object, float), -forces[k] * np.asarray(c.normal, float) * scale
            ax.annotate("", xy=at + vec, xytext=at, arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[6], lw=1.6), zorder=6)
            ax.text(*(at + vec * 1.1), f"{forces[k]:.3f}", fontsize=7, color=OKABE_ITO[6], ha="center", va="center", zorder=7, gid=FORCE_LABEL)
        if palm > 0:
            low = np.asarray(palm_contact(obj, pose).point_object, float)
            ax.annotate("", xy=(low[0], palm * scale), xytext=(low[0], 0.0), arrowprops=dict(arrowstyle="-|>", color=OKABE_ITO[3], lw=1.6), zorder=6)
            ax.text(low[0] + 0.6, palm * scale * 0.5, f"palm {palm:.3f}", fontsize=7, color=OKABE_ITO[3], gid=FORCE_LABEL)
    else:
        draw_object(ax, obj, pose[:2], pose[2], facecolor="none", edgecolor=OKABE_ITO[5], ls="--")
        ax.text(0, float(np.max(ends[:, 1])) + 1, "no stable grasp\n(complete model)", ha="center", va="bottom", fontsize=10)
    stops = "" if not np.isfinite(float(d.stop_left)) else f", stops {float(d.stop_left):.2f}/{float(d.stop_right):.2f}"
    deg = float(np.degrees(pose[2]))
    pose_line = f"rotation {0.0 if abs(deg) < 0.05 else deg:.1f} deg" if held else ""  # never "-0.0"
    lines = [outcome, pose_line, f"{type(obj).__name__}, $b_r$={float(d.base):g}, $\\rho$={float(d.rho):g}{stops}"]
    ax.set_title(title or "\n".join(line for line in lines if line), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-span - 1, span + 1)
    top = max(float(np.max(ends[:, 1])), float(np.max(starts[:, 1])), float(np.max(outline_points(obj, pose)[:, 1]))) + 2
    ax.set_ylim(-1.5, top + (0 if held else 3))
    ax.set_xlabel("x [$r_1$]")
    ax.set_ylabel("y [$r_1$]")
    return ax


def outline_points(obj, pose=None):
    """The object's outline points (:func:`gripdesign.object_outline`) as a NumPy array."""
    from gripdesign.objects.shapes import outline

    return np.asarray(outline(obj, None if pose is None else np.asarray(pose, float)), dtype=float)


def draw_shape_figure(design: Design, obj, result, path):
    """One drawing of a shape's grasp (:func:`draw_shape_grasp`) to ``path`` (PNG)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 6), dpi=150)
    draw_shape_grasp(ax, design, obj, result)
    fig.text(0.01, 0.01, "arrows: each link's total contact force on the object (units of T)", fontsize=7, color="#444444")
    fig.tight_layout(rect=(0, 0.03, 1, 1))  # the caption below the axes, clear of the force labels
    separate_labels(fig)
    fig.savefig(path)
    plt.close(fig)
    return path


def _hidden_texts(fig) -> set:
    """ids of the Text artists of ``fig`` that a draw leaves out although each is visible itself:
    those of hidden axes, axes drawn without their axis lines (``axis("off")``), hidden legends,
    and tick labels of ticks the locator did not place inside the view interval."""
    from matplotlib.text import Text

    hidden = set()
    for ax in fig.axes:
        if not ax.get_visible():
            hidden.update(id(t) for t in ax.findobj(Text))
            continue
        for axis in (ax.xaxis, ax.yaxis):
            if not (ax.axison and axis.get_visible()):
                hidden.update(id(t) for t in axis.findobj(Text))
                continue
            # as matplotlib decides which ticks to draw: in the axis' scale (log, ...), within a
            # relative 1e-10 of the view interval's width
            scale = axis.get_transform()
            lo, hi = sorted(scale.transform(np.asarray(axis.get_view_interval(), float)))
            tol = 1e-10 * (hi - lo)
            for locs, ticks in ((axis.get_majorticklocs(), axis.get_major_ticks()), (axis.get_minorticklocs(), axis.get_minor_ticks())):
                where = scale.transform(np.asarray(locs, float)) if len(locs) else np.zeros(0)
                for k, tick in enumerate(ticks):
                    if k >= len(where) or not lo - tol <= where[k] <= hi + tol:
                        hidden.update((id(tick.label1), id(tick.label2)))
    for legend in [ax.get_legend() for ax in fig.axes] + list(fig.legends):
        if legend is not None and not legend.get_visible():
            hidden.update(id(t) for t in legend.findobj(Text))
    return hidden


def figure_texts(fig) -> list:
    """``[(text, bbox)]``: every Text artist of ``fig`` that a draw shows (titles, suptitles, axis
    and tick labels, legend entries and titles, annotations, contour labels) with its window extent
    in pixels, clipped to its clip box where it is clipped. Draws ``fig`` first."""
    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    hidden = _hidden_texts(fig)
    out = []
    for t in fig.findobj(Text):
        if id(t) in hidden or not t.get_visible() or not t.get_text().strip():
            continue
        box = t.get_window_extent(renderer)
        clip = t.get_clip_box() if t.get_clip_on() else None
        if clip is not None:
            box = Bbox.intersection(box, clip)
            if box is None:
                continue
        out.append((t, box))
    return out


def text_overlaps(fig, tol: float = 0.5) -> list:
    """``[(a, b)]``: the pairs of drawn texts of ``fig`` (:func:`figure_texts`) whose window extents
    overlap by more than ``tol`` pixels in both x and y, each text as its string; empty when no
    text runs into another. Tick labels that merely touch (overlap <= ``tol``) pass."""
    texts = figure_texts(fig)
    pairs = []
    for i, (a, ba) in enumerate(texts):
        for b, bb in texts[i + 1:]:
            dx = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
            dy = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
            if dx > tol and dy > tol:
                pairs.append((a.get_text(), b.get_text()))
    return pairs


def texts_outside(fig, tol: float = 0.5) -> list:
    """The strings of the drawn texts of ``fig`` that reach more than ``tol`` pixels beyond the
    figure's edges (cut off in the saved file)."""
    w, h = fig.canvas.get_width_height()
    return [t.get_text() for t, b in figure_texts(fig) if b.x0 < -tol or b.y0 < -tol or b.x1 > w + tol or b.y1 > h + tol]


def _push(text, delta):
    """Move ``text`` (placed in data coordinates) by ``delta`` pixels."""
    ax = text.axes
    xy = ax.transData.transform(text.get_position()) + delta
    text.set_position(ax.transData.inverted().transform(xy))


def separate_labels(fig, gid: str = FORCE_LABEL, pad: float = 2.0, rounds: int = 200):
    """Move the texts of ``fig`` tagged ``gid`` (the force labels of :func:`draw_grasp` and
    :func:`draw_complete_grasp`) apart until no two in one axes overlap: each overlapping pair
    is pushed apart along the axis of its smaller overlap, half each, plus ``pad`` pixels. Only
    positions change, never a string; call it once the figure's layout is final."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        labels = [t for t in ax.texts if t.get_gid() == gid and t.get_visible()]
        for _ in range(rounds):
            pair = _first_overlap([t.get_window_extent(renderer) for t in labels])
            if pair is None:
                break
            (i, a), (j, b) = pair
            dx = min(a.x1, b.x1) - max(a.x0, b.x0)
            dy = min(a.y1, b.y1) - max(a.y0, b.y0)
            axis = 0 if dx < dy else 1
            gap = (dx if axis == 0 else dy) / 2 + pad
            sign = 1.0 if (b.x0 + b.x1, b.y0 + b.y1)[axis] >= (a.x0 + a.x1, a.y0 + a.y1)[axis] else -1.0
            step = np.zeros(2)
            step[axis] = sign * gap
            _push(labels[i], -step)
            _push(labels[j], step)
    return fig


def _first_overlap(boxes):
    """The first pair ``((i, box_i), (j, box_j))`` of overlapping boxes, or None."""
    for i, a in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            b = boxes[j]
            if min(a.x1, b.x1) > max(a.x0, b.x0) and min(a.y1, b.y1) > max(a.y0, b.y0):
                return (i, a), (j, b)
    return None
