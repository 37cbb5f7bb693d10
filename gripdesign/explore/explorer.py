"""The interactive explorer: ipywidgets controls, a to-scale drawing, readouts and maps.

``notebooks/explorer.ipynb`` shows :class:`Explorer`; ``gripdesign explore`` serves that notebook
with Voila (``pip install -e ".[explore]"``). Every quantity is in the model's units (docs/model.md
section 1: lengths in r1, forces in T, K_g in T/r1, Q_k in (T/r1)^2); the readouts add mm and N
for the r1 [mm] and T [N] typed in the panel (:mod:`gripdesign.io.units` for the scales).

Latency: a design change runs one study-model analysis (the compiled 16-point batch) and two
matplotlib renders; the maps over (b_r, rho) are the analyses of a fixed grid, computed once per
(l1, l2, t, rho_slope, stops) and kept, in a background thread, so they never hold the panel up.
Clicking a map picks that (b_r, rho) (ipyevents reports the click in image pixels).
"""

from __future__ import annotations

import io
import math
import threading
import time
from typing import NamedTuple

import numpy as np

from gripdesign.codes import LINK_NAMES, OUTCOMES
from gripdesign.design import Design, validate
from gripdesign.models.complete.analysis import analyze_complete
from gripdesign.models.protocol import get_model, model_names
from gripdesign.models.study.analysis import analyze

#: Map grids: (base values, rho values, radius values), units of r1. ``study`` is the study's
#: (b_r, rho) grid with radii 4..16 step 0.25 (10 192 analyses); ``coarse`` and ``tiny`` are for
#: slow machines, ``test`` (16 analyses: the compiled batch of one analysis serves it) for the
#: browser test. ``GRIPDESIGN_EXPLORE_GRID`` picks one for the notebook.
GRIDS = {
    "study": (np.arange(2.0, 14.01, 1.0), np.round(np.arange(0.5, 2.001, 0.1), 10), np.arange(4.0, 16.001, 0.25)),
    "coarse": (np.arange(2.0, 14.01, 2.0), np.arange(0.5, 2.001, 0.25), np.arange(4.0, 16.001, 1.0)),
    "tiny": (np.array([4.0, 8.0, 12.0]), np.array([0.5, 1.0, 1.5, 2.0]), np.arange(4.0, 16.001, 1.5)),
    "test": (np.array([4.0, 8.0]), np.array([0.8, 1.4]), np.array([6.0, 9.0, 12.0, 15.0])),
}
#: Slider settings: name -> (label, min, max, step, default). Lengths in r1, angles in rad.
SLIDERS = {
    "base": ("b_r", 1.0, 16.0, 0.1, 6.0),
    "rho": ("rho", 0.3, 2.5, 0.01, 1.0),
    "radius": ("O_r", 2.0, 18.0, 0.05, 10.0),
    "l1": ("l1", 4.0, 20.0, 0.5, 12.0),
    "l2": ("l2", 4.0, 20.0, 0.5, 12.0),
    "thickness": ("t", 0.0, 2.0, 0.05, 0.5),
    "rho_slope": ("rho slope", -0.3, 0.3, 0.005, 0.0),
    "stop_left": ("stop L [rad]", 0.0, 1.5, 0.01, 0.40),
    "stop_right": ("stop R [rad]", 0.0, 1.5, 0.01, 0.35),
    "mu": ("mu", 0.0, 1.5, 0.01, 0.0),
    "mu_palm": ("mu palm", 0.0, 1.5, 0.01, 0.0),
}
#: The controls a map depends on (a change of base, rho or radius only moves the marker).
MAP_KEYS = ("l1", "l2", "thickness", "rho_slope", "stops_on", "stop_left", "stop_right")
COLORS = ("#56B4E9", "#E69F00", "#D55E00", "#009E73")  # Okabe-Ito: left finger, right finger, forces, palm
TANGENTIAL_COLOR = "#000000"  # the tangential (friction) forces
#: The frictional contacts, in the order of the friction model's per-contact fields.
CONTACTS = tuple(LINK_NAMES) + ("palm",)


class Maps(NamedTuple):
    """Maps over (b_r, rho): ``max_radius`` (largest O_r held on the grid, NaN: none) and
    ``immobilized`` (width max - min of the immobilized O_r, NaN: none), both (n_base, n_rho), r1."""

    base: np.ndarray
    rho: np.ndarray
    max_radius: np.ndarray
    immobilized: np.ndarray


def compute_maps(grid, l1=12.0, l2=12.0, thickness=0.5, rho_slope=0.0, stops=None) -> Maps:
    """Analyse every (b_r, rho, O_r) of ``grid`` (one batched :func:`gripdesign.analyze`) and reduce
    over O_r to the two maps of :class:`Maps` (held = any outcome but failed, docs/model.md section 6)."""

    bases, rhos, radii = grid
    b, r, o = np.meshgrid(bases, rhos, radii, indexing="ij")
    left, right = stops if stops else (None, None)
    design = Design(base=b, rho=r, l1=l1, l2=l2, thickness=thickness, rho_slope=rho_slope, stop_left=left, stop_right=right)
    outcome = np.asarray(analyze(design, o).outcome)
    held = outcome != OUTCOMES.index("failed")
    imm = outcome == OUTCOMES.index("immobilized")
    max_radius = np.where(held.any(-1), np.max(np.where(held, o, -np.inf), axis=-1), np.nan)
    top = np.max(np.where(imm, o, -np.inf), axis=-1)
    bottom = np.min(np.where(imm, o, np.inf), axis=-1)
    return Maps(np.asarray(bases), np.asarray(rhos), max_radius, np.where(imm.any(-1), top - bottom, np.nan))


def finger_points(theta, base, l1, l2, l1_right=None, l2_right=None):
    """(6, 2) joints and tips J1, J2, tip_L, J3, J4, tip_R of the angles th1..th4 (docs/model.md section 2)."""
    th1, th2, th3, th4 = (float(v) for v in theta)
    l1r = l1 if l1_right is None else l1_right
    l2r = l2 if l2_right is None else l2_right
    j1 = np.array([-base / 2, 0.0])
    j2 = j1 + l1 * np.array([-math.cos(th1), math.sin(th1)])
    tl = j2 + l2 * np.array([-math.cos(th1 + th2), math.sin(th1 + th2)])
    j3 = np.array([base / 2, 0.0])
    j4 = j3 + l1r * np.array([math.cos(th3), math.sin(th3)])
    tr = j4 + l2r * np.array([math.cos(th3 + th4), math.sin(th3 + th4)])
    return np.array([j1, j2, tl, j3, j4, tr])


def hand_limits(design, radius):
    """((x_lo, x_hi), (y_lo, y_hi)) of the drawing: the fingers' full reach and the disc, in r1."""
    span = float(design.base) / 2 + float(design.l1) + float(design.l2)
    return (-span - 1, span + 1), (-1.5, max(span, 2 * radius + 4))


def _closest(p, a, b):
    """The point of segment ab closest to p."""
    e = b - a
    s = 0.0 if e @ e == 0 else float(np.clip((p - a) @ e / (e @ e), 0.0, 1.0))
    return a + s * e


def draw_hand(ax, design, radius, state: dict, units=None):
    """Draw the hand and disc of ``state`` (``theta``, ``position``, ``forces`` (4,), ``palm_force``,
    ``outcome``) to scale, in units of r1, with the contact forces as arrows (length ~ force).

    Links are capsules of half-width t; a failed grasp shows the open hand and a dashed disc.
    """
    import matplotlib.patches as mpatches

    base, t = float(design.base), float(design.thickness)
    l1, l2 = float(design.l1), float(design.l2)
    span = base / 2 + l1 + l2
    ax.add_patch(mpatches.Rectangle((-span - 1, -1.2), 2 * span + 2, 1.2, facecolor="#dddddd", edgecolor="#555555", hatch="//", lw=0.8))
    held = state["position"] is not None and state["outcome"] != "failed"
    if held:
        theta, p = state["theta"], np.asarray(state["position"], float)
    else:
        stop = lambda s: 0.0 if s is None else float(s)  # noqa: E731  (open pose: on the stops)
        theta, p = (stop(design.stop_left), 0.0, stop(design.stop_right), 0.0), np.array([0.0, radius + 1.0])
    pts = finger_points(theta, base, l1, l2, design.l1_right, design.l2_right)
    links = [(pts[0], pts[1]), (pts[1], pts[2]), (pts[3], pts[4]), (pts[4], pts[5])]
    for k, (a, b) in enumerate(links):
        ax.add_patch(mpatches.Polygon(capsule(a, b, max(t, 0.05)), closed=True, facecolor=COLORS[k // 2], edgecolor="k", lw=0.8, alpha=0.9, zorder=2))
    ax.plot(pts[[0, 1, 3, 4], 0], pts[[0, 1, 3, 4], 1], "o", color="k", ms=3, zorder=5)
    for stop, j, sgn in ((design.stop_left, pts[0], -1.0), (design.stop_right, pts[3], 1.0)):
        if stop is not None:  # a short wall at theta_lim from the proximal joint
            e = j + 3.0 * np.array([sgn * math.cos(float(stop)), math.sin(float(stop))])
            ax.plot([j[0], e[0]], [j[1], e[1]], color="#CC79A7", lw=2.5, zorder=1)
    ax.add_patch(mpatches.Circle(p, radius, facecolor="#f4f4f4" if held else "none", edgecolor="k", lw=1.2, ls="-" if held else "--", zorder=3))
    if held:
        tails, normal, tangential, palm = contact_vectors(p, radius, links, state)
        scale = 0.35 * radius / max(np.max(np.linalg.norm(normal + tangential, axis=1), initial=0.0), 1e-12)
        for tail, vec, on_palm in zip(tails, normal, palm):
            if not on_palm:
                ax.text(*(tail + 1.25 * scale * vec), f"{np.linalg.norm(vec):.3f}", fontsize=7, color=COLORS[2], ha="center", va="center", zorder=7)
        if len(tails):
            ax.quiver(tails[:, 0], tails[:, 1], scale * normal[:, 0], scale * normal[:, 1], angles="xy", scale_units="xy", scale=1,
                      color=[COLORS[3] if c else COLORS[2] for c in palm], width=0.006, zorder=6)
            slip = np.linalg.norm(tangential, axis=1) > 0
            if slip.any():  # friction: the tangential forces, from the same contact points
                ax.quiver(tails[slip, 0], tails[slip, 1], scale * tangential[slip, 0], scale * tangential[slip, 1], angles="xy", scale_units="xy", scale=1,
                          color=TANGENTIAL_COLOR, width=0.005, zorder=6, gid="tangential")
    else:
        ax.text(0, radius + 1.0, "no stable grasp", ha="center", va="center", fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlim(*hand_limits(design, radius)[0])
    ax.set_ylim(*hand_limits(design, radius)[1])
    ax.set_xlabel("x [$r_1$]" + (f"   ($r_1$ = {units.r1_mm:g} mm)" if units else ""))
    ax.set_ylabel("y [$r_1$]")
    return ax


def contact_vectors(p, radius, links, state: dict):
    """The forces the hand puts on the disc, per touching contact (a link with a positive normal
    force, then the palm): the contact point p - O_r n on the disc's rim (tails (k, 2)), the normal
    force f_n n and the tangential force f_t t with t = (-n_y, n_x) (docs/friction.md; zero where the
    state has no ``tangential_forces``), and whether it is the palm (k,). n is the unit normal from
    the link's axis (the palm: (0, 1)) to the disc's centre p; units of T."""
    forces = np.nan_to_num(np.asarray(state["forces"], float))
    palm_f = float(state["palm_force"] or 0.0)
    given = state.get("tangential_forces") or {}
    ft = np.nan_to_num(np.array([float(given.get(c) if given.get(c) is not None else 0.0) for c in CONTACTS]))
    rows = []
    for k, (a, b) in enumerate(links):
        if forces[k] > 0:
            q = _closest(p, a, b)
            n = (p - q) / max(np.linalg.norm(p - q), 1e-12)
            rows.append((p - radius * n, forces[k] * n, ft[k] * np.array([-n[1], n[0]]), False))
    if palm_f > 0:
        rows.append((np.array([p[0], 0.0]), np.array([0.0, palm_f]), np.array([-ft[4], 0.0]), True))
    tails, normal, tangential = (np.array([r[i] for r in rows], float).reshape(-1, 2) for i in range(3))
    return tails, normal, tangential, np.array([r[3] for r in rows], bool)


def capsule(a, b, r, n: int = 12):
    """(2n, 2) outline of the capsule of radius ``r`` around segment ab (a link of thickness t)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    u = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    s = np.linspace(0.0, np.pi, n)[:, None]
    return np.concatenate([b + r * (np.cos(s) * -v + np.sin(s) * u), a + r * (np.cos(s) * v - np.sin(s) * u)])


def figure(width: float, height: float, dpi: int = 90):
    """A matplotlib Figure on an Agg canvas (no pyplot: nothing global to close or leak)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def png(fig) -> bytes:
    """``fig`` as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def state_of(result, model) -> dict:
    """The drawing/readout state of an unbatched analysis: ``model.to_dict(result)`` (``model`` a
    :class:`gripdesign.GraspModel` or its name) with ``forces`` (link forces, T) added."""

    d = get_model(model).to_dict(result)
    d["forces"] = d["contact_forces"] if d["contact_forces"] is not None else [None] * 4
    return d


def reports_contact_modes(model) -> bool:
    """Whether the grasp model ``model`` (an object of :mod:`gripdesign.models.protocol`) reports
    each contact's mode (a ``contact_mode`` column), as the complete model does."""
    return "contact_mode" in model.columns


def _fmt(v, digits=4):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}g}"


def readout_html(d: dict, units, complete: bool) -> str:
    """The readout table of a state dict: position, contact forces, palm force, Q_k and holding
    forces, each in model units (r1, T) and in mm / N for ``units`` (:class:`gripdesign.io.units.Units`).
    ``complete``: the model reports contact modes (:func:`reports_contact_modes`): they are shown,
    and the study model's fragile flag is not."""
    from gripdesign.io.units import scale

    if d["position"] is None or d["outcome"] == "failed":
        return "<p>No stable grasp: nothing to report.</p>"
    rows = [("position [r1]", d["position"], "length", "mm"), ("contact forces f1..f4 [T]", d["forces"], "force", "N"), ("palm force [T]", [d["palm_force"]], "force", "N")]
    rows.append(("stop torques L, R [T r1]", d["stop_torques"], "torque", "N mm"))
    rows.append(("Q_k = det K_g [(T/r1)^2]", [d.get("Q_k")], "Q_k", "N^2/mm^2"))
    if d.get("holding_force"):
        h = d["holding_force"]
        rows.append(("holding +x, -x, +y, min [T]", [h[k] for k in ("+x", "-x", "+y", "min")], "force", "N"))
    if d.get("tangential_forces"):  # the friction model: tangential forces and the holding force with friction
        rows.append(("tangential f1..f4, palm [T]", list(d["tangential_forces"].values()), "force", "N"))
        if d.get("friction_holding"):
            rows.append(("holding with friction, min [T]", [d["friction_holding"]["min"]], "force", "N"))
    html = ["<table class='gd-table'><tr><th></th><th>model units</th><th>physical</th></tr>"]
    for label, values, kind, unit in rows:
        phys = scale(list(values), kind, units)
        html.append(f"<tr><td>{label}</td><td>{', '.join(_fmt(v) for v in values)}</td><td>{', '.join(_fmt(v) for v in phys)} {unit}</td></tr>")
    html.append("</table>")
    if complete:
        html.append(f"<p>contacts: {d.get('contact_mode')}" + ("; immobilized" if d.get("immobilized") else "") + "</p>")
    elif d.get("fragile"):
        html.append("<p><b>fragile</b>: a contact sits within 0.25 r1 of a link end (pole window)</p>")
    return "".join(html)


def map_image(maps: Maps | None, stops_on: bool):
    """(RGBA pixels (h, w, 4), panel geometry) of the max-O_r map (and, with stops, the
    immobilized-range map), without the marker (:func:`mark` adds it). Geometry: per panel
    (x0, y0, x1, y1) in image pixels from the top left and the limits (rho_lo, rho_hi, base_lo, base_hi)."""
    panels = 2 if stops_on else 1
    fig = figure(4.2 * panels, 3.4)
    axes = [fig.add_subplot(1, panels, i + 1) for i in range(panels)]
    for i, ax in enumerate(axes):
        if maps is not None:
            values = maps.max_radius if i == 0 else maps.immobilized
            mesh = ax.pcolormesh(maps.rho, maps.base, values, shading="nearest", cmap="viridis" if i == 0 else "magma")
            fig.colorbar(mesh, ax=ax, label="max $O_r$ [$r_1$]" if i == 0 else "width of the $O_r$ range [$r_1$]")
            ax.set_xlim(*_limits(maps.rho))
            ax.set_ylim(*_limits(maps.base))
        else:
            ax.text(0.5, 0.5, "computing the map ...", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(r"$\rho$")
        ax.set_ylabel("$b_r$")
        ax.set_title("largest disc held, max $O_r$ (study model)" if i == 0 else "range of $O_r$ immobilized", fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    width, height = fig.canvas.get_width_height()
    geometry = []
    for ax in axes:
        bb = ax.get_position()
        geometry.append(((bb.x0 * width, (1 - bb.y1) * height, bb.x1 * width, (1 - bb.y0) * height), (*ax.get_xlim(), *ax.get_ylim())))
    return np.asarray(fig.canvas.buffer_rgba()).copy(), geometry


def mark(rgba, geometry, marker) -> bytes:
    """PNG of the map pixels ``rgba`` with the design ``marker`` = (rho, b_r) drawn on every panel
    (an orange disc in a white ring; nothing where it falls outside a panel)."""
    from PIL import Image

    img = rgba.copy()
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    for (x0, y0, x1, y1), (r0, r1_, b0, b1) in geometry:
        px = x0 + (marker[0] - r0) / (r1_ - r0) * (x1 - x0)
        py = y1 - (marker[1] - b0) / (b1 - b0) * (y1 - y0)
        if not (x0 <= px <= x1 and y0 <= py <= y1):
            continue
        d2 = (xx - px) ** 2 + (yy - py) ** 2
        img[d2 <= 64] = (255, 255, 255, 255)
        img[d2 <= 30] = (213, 94, 0, 255)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _limits(values):
    step = (values[1] - values[0]) / 2 if len(values) > 1 else 0.5
    return float(values[0] - step), float(values[-1] + step)


def pick(geometry, px: float, py: float):
    """(rho, b_r) under the image pixel (px, py) of a map (:func:`map_image`'s geometry), or None."""
    for (x0, y0, x1, y1), (r0, r1_, b0, b1) in geometry:
        if x0 <= px <= x1 and y0 <= py <= y1:
            return r0 + (px - x0) / (x1 - x0) * (r1_ - r0), b1 - (py - y0) / (y1 - y0) * (b1 - b0)
    return None


class Explorer:
    """The explorer panel: ``Explorer().widget`` is an ipywidgets box (display it in a notebook).

    ``grid``: a key of :data:`GRIDS` or a (bases, rhos, radii) triple for the maps. ``warm``:
    compute, in the background, the map with the default stops and the complete model's first
    analysis, so that switching either on later is fast. ``r1_mm``, ``tension_N``: the physical
    scale of the readouts (editable in the panel).
    """

    def __init__(self, grid="study", warm: bool = True, r1_mm: float = 8.0, tension_N: float = 5.0):
        import ipywidgets as w

        self.grid = GRIDS[grid] if isinstance(grid, str) else grid
        self.sliders = {k: w.FloatSlider(value=v, min=lo, max=hi, step=st, description=label, continuous_update=False, readout_format=".3g", style={"description_width": "90px"})
                        for k, (label, lo, hi, st, v) in SLIDERS.items()}
        self.stops_on = w.ToggleButton(value=False, description="stops", tooltip="proximal joint stops on / off")
        self.palm_same = w.Checkbox(value=True, description="palm mu = mu", indent=False)
        self.model = w.ToggleButtons(options=list(model_names()), value="study", description="model")
        self.r1 = w.BoundedFloatText(value=r1_mm, min=1e-3, max=1e4, step=0.5, description="r1 [mm]")
        self.tension = w.BoundedFloatText(value=tension_N, min=1e-3, max=1e6, step=0.5, description="T [N]")
        self.hand, self.map = w.Image(format="png"), w.Image(format="png")
        self.outcome, self.readout, self.status, self.map_note = w.HTML(), w.HTML(), w.HTML(), w.HTML()
        self.map_note.add_class("gd-map-note")
        self.outcome.add_class("gd-outcome")
        self.status.add_class("gd-status")
        self.map.add_class("gd-map")
        self.hand.add_class("gd-hand")
        self.maps: dict = {}
        self._images: dict = {}  # (map key, stops on) -> map_image(...)
        self._map_seconds: dict = {}  # map key -> seconds its analyses took
        self.geometry: list = []
        self.last_update_s = math.nan
        self._hold, self._lock, self._worker = False, threading.Lock(), None
        self.widget = self._layout(w)
        for ctl in [*self.sliders.values(), self.stops_on, self.palm_same, self.model, self.r1, self.tension]:
            ctl.observe(self.update, names="value")
        self._click_events()
        self.maps[self.map_key()] = self.compute(self.map_key())
        self.update()
        if warm:
            threading.Thread(target=self._warm, daemon=True).start()

    def _layout(self, w):
        s = self.sliders
        stops = w.VBox([self.stops_on, s["stop_left"], s["stop_right"]])
        friction = w.VBox([w.HTML("<b>Friction</b> (the friction model; the others are frictionless)"), s["mu"], self.palm_same, s["mu_palm"]])
        controls = w.VBox([w.HTML("<b>Design</b> (lengths in r1, angles in rad)"), s["base"], s["rho"], s["radius"], s["l1"], s["l2"], s["thickness"], s["rho_slope"], stops,
                           self.model, friction, w.HTML("<b>Physical scale</b> of the readouts"), self.r1, self.tension], layout=w.Layout(width="340px"))
        readouts = w.VBox([self.readout, self.status], layout=w.Layout(width="520px"))
        maps = w.VBox([w.HTML("<b>Maps</b> over (rho, b_r) for the current l1, l2, t, slope and stops: click to pick a design"), self.map_note, self.map])
        top = w.HBox([self.hand, readouts], layout=w.Layout(align_items="flex-start"))
        return w.VBox([self.outcome, w.HBox([controls, w.VBox([top, maps])], layout=w.Layout(align_items="flex-start"))])

    def _click_events(self):
        try:
            from ipyevents import Event
        except ImportError:  # pragma: no cover  (clicking the map needs ipyevents; the rest works)
            self._events = None
            return
        self._events = Event(source=self.map, watched_events=["click"])
        self._events.on_dom_event(lambda e: self.click(e.get("dataX", e.get("relativeX")), e.get("dataY", e.get("relativeY"))))

    def click(self, px, py):
        """Pick the design under image pixel (px, py) of the map: sets the b_r and rho sliders."""
        hit = None if px is None or py is None else pick(self.geometry, float(px), float(py))
        if hit is None:
            return
        rho, base = hit
        self._hold = True
        try:
            for name, v in (("rho", rho), ("base", base)):
                sl = self.sliders[name]
                sl.value = float(np.clip(round(v / sl.step) * sl.step, sl.min, sl.max))
        finally:
            self._hold = False
        self.update()

    def design(self):
        """The :class:`gripdesign.Design` of the controls (units of r1)."""

        v = {k: s.value for k, s in self.sliders.items()}
        on = self.stops_on.value
        return Design(base=v["base"], rho=v["rho"], l1=v["l1"], l2=v["l2"], thickness=v["thickness"], rho_slope=v["rho_slope"],
                         stop_left=v["stop_left"] if on else None, stop_right=v["stop_right"] if on else None,
                         mu=v["mu"], mu_palm=None if self.palm_same.value else v["mu_palm"])

    def units(self):
        from gripdesign.io.units import Units

        return Units(float(self.r1.value), float(self.tension.value))

    def map_key(self):
        v = {k: s.value for k, s in self.sliders.items()}
        on = self.stops_on.value
        return (v["l1"], v["l2"], v["thickness"], v["rho_slope"], on, v["stop_left"] if on else None, v["stop_right"] if on else None)

    def compute(self, key) -> Maps:
        l1, l2, t, slope, on, left, right = key
        t0 = time.perf_counter()
        maps = compute_maps(self.grid, l1, l2, t, slope, (left, right) if on else None)
        self._map_seconds[key] = time.perf_counter() - t0
        return maps

    def analyze(self, design, radius) -> dict:
        """The state dict (:func:`state_of`) of the current model for ``design`` at ``radius``."""

        model = get_model(self.model.value)
        result = model.analyze(design, radius)
        d = state_of(result, model)
        d.setdefault("Q_k", float(result.Q_k))  # the complete model's JSON has no Q_k
        return d

    def update(self, *_):
        """Recompute and redraw for the controls' values (called on every control change)."""
        if self._hold:
            return

        t0 = time.perf_counter()
        design, radius = self.design(), float(self.sliders["radius"].value)
        try:
            validate(design, radius)
        except ValueError as exc:
            self.outcome.value = f"<span style='color:#D55E00'>{exc}</span>"
            return
        d = self.analyze(design, radius)
        (x0, x1), (y0, y1) = hand_limits(design, radius)
        fig = figure(5.4, 0.8 + 4.6 * (y1 - y0) / (x1 - x0))
        ax = fig.add_axes((0.11, 0.7 / fig.get_figheight(), 0.86, 1 - 0.9 / fig.get_figheight()))
        draw_hand(ax, design, radius, d, self.units())
        self.hand.value = png(fig)
        self.hand.width, self.hand.height = (str(n) for n in fig.canvas.get_width_height())
        note = " (fragile)" if d.get("fragile") else ""
        model = get_model(self.model.value)
        self.outcome.value = f"<h3 style='margin:4px 0'>outcome: <span class='gd-outcome-name'>{d['outcome']}</span>{note} <small>({d['status']}, {model.name} model)</small></h3>"
        self.readout.value = readout_html(d, self.units(), reports_contact_modes(model))
        self.refresh_map()
        self.last_update_s = time.perf_counter() - t0
        self.status.value = f"<small>updated in {self.last_update_s:.2f} s</small>"

    def refresh_map(self):
        """Show the maps with the current design marked; start the map worker if they are not computed."""
        key = self.map_key()
        if key not in self.maps:
            with self._lock:
                if self._worker is None:
                    self._worker = threading.Thread(target=self._map_worker, daemon=True)
                    self._worker.start()
        self._show_map()

    def _show_map(self):
        key = self.map_key()
        maps = self.maps.get(key)
        image_key = (key if maps is not None else None, self.stops_on.value)
        if image_key not in self._images:
            self._images[image_key] = map_image(maps, self.stops_on.value)
        rgba, self.geometry = self._images[image_key]
        n = len(self.grid[0]) * len(self.grid[1]) * len(self.grid[2])
        self.map_note.value = ("<small>computing the map for these settings ...</small>" if maps is None
                               else f"<small>map ready: {n} analyses in {self._map_seconds.get(key, math.nan):.1f} s</small>")
        self.map.value = mark(rgba, self.geometry, (self.sliders["rho"].value, self.sliders["base"].value))
        self.map.width, self.map.height = str(rgba.shape[1]), str(rgba.shape[0])  # natural size: clicks map 1:1

    def _map_worker(self):
        while True:
            key = self.map_key()
            if key not in self.maps:
                self.maps[key] = self.compute(key)
            with self._lock:
                if self.map_key() in self.maps:
                    self._worker = None
                    break
        self._show_map()

    def _warm(self):
        """Background warm-up: the default-stops map, one analysis with stops and one of the complete model."""

        v = {k: s.value for k, s in self.sliders.items()}
        key = (v["l1"], v["l2"], v["thickness"], v["rho_slope"], True, v["stop_left"], v["stop_right"])
        if key not in self.maps:
            self.maps[key] = self.compute(key)
        design = self.design()
        analyze(design._replace(stop_left=v["stop_left"], stop_right=v["stop_right"]), float(v["radius"]))
        analyze_complete(design, float(v["radius"]))


def notebook_cells() -> list:
    """The cells of ``notebooks/explorer.ipynb`` (also what ``gripdesign explore`` serves)."""
    import nbformat.v4 as nbf

    intro = (
        "# Design explorer\n\n"
        "Move a slider and the hand closes on the disc (to scale, lengths in units of the proximal pulley radius $r_1$; "
        "arrows: contact forces on the disc, units of the tendon tension $T$). Readouts in model units and in mm / N for the "
        "$r_1$ and $T$ of the panel. Maps: the largest disc held over $(\\rho, b_r)$ and, with stops, the range of discs "
        "immobilized; the orange dot is the current design, a click on a map picks one. "
        "Served by `gripdesign explore` (Voila, `pip install -e \".[explore]\"`)."
    )
    code = (
        "import os\n"
        "from gripdesign import Explorer\n\n"
        "explorer = Explorer(grid=os.environ.get('GRIPDESIGN_EXPLORE_GRID', 'study'), warm=os.environ.get('GRIPDESIGN_EXPLORE_WARM', '1') != '0')\n"
        "explorer.widget"
    )
    return [nbf.new_markdown_cell(intro, id="intro"), nbf.new_code_cell(code, id="explorer")]


def write_notebook(path) -> None:
    """Write the explorer notebook (no outputs) to ``path``."""
    import nbformat
    import nbformat.v4 as nbf

    nb = nbf.new_notebook(cells=notebook_cells(), metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
    nbformat.write(nb, str(path))
