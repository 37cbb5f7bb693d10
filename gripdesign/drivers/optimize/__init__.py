r"""Gradient-based design optimization (``gripdesign optimize``).

Objectives (all maximized, all differentiable through the implicit differentiation
of the equilibria in :mod:`gripdesign.models.study.equilibria`):

``max-radius``
    the top $r^*(\xi)$ of the contiguous range of object radii held from the smallest radius of
    interest $r_{min}$ (``--r-range MIN MAX``, default 4 17): every radius in $[r_{min}, r^*]$ is
    grasped, so an island of grasps above a gap does not count. A grasp margin
    $m(r;\xi)$ (:func:`grasp_margin`) is positive exactly where a stable equilibrium
    exists: per candidate equilibrium it is the smallest of the real contact forces,
    the contact-length slacks $(c_i - e)/l_i$ and $(l_i - c_i - e)/l_i$, the multipliers of the
    active constraints, the slacks of the inactive ones and the stability margin
    (smallest curvature of the Lagrangian on the free directions; it vanishes at the
    fold of the equilibrium branch), and $m$ is the largest over the candidates. $e$ is the
    end margin: ``FRAGILE_MARGIN`` by default, so that a *fragile* grasp (a contact within
    $e$ of a link end, the pole window of docs/model.md section 10) counts as a failure; 0 with
    ``include_fragile``. $r^*$ is the first sign change of $m$ above $r_{min}$ on a radius scan,
    refined by bracketing, and differentiated implicitly, $\mathrm{d}r^*/\mathrm{d}\xi = -m_\xi/m_r$,
    with the candidate that defines $r^*$ held fixed. At a fold $m \sim \sqrt{r^* - r}$, so the
    ratio is evaluated at $r^*-\delta$ and $r^*-4\delta$ and extrapolated in
    $\sqrt\delta$ (exact to first order for both folds and linear crossings). A gap narrower
    than the scan step is invisible to the scan: :func:`optimize` checks every start's best
    design on a 0.01 radius grid and reports the verified value.
``max-radius-any``
    the largest radius grasped anywhere in the window (islands above gaps included), same
    margin, scan and derivative.
``stiffness``
    $Q_k = \det K_g$ of the selected grasp, averaged over one or more radii
    (``log=True``: $\log Q_k$).
``holding``
    the minimum holding force $H_{min}$ of an immobilized grasp, averaged over radii.
``immobilized-range``
    a smooth surrogate of the length of the range of radii that are immobilized:
    $\sum_i \Delta r\,\sigma(m_{imm}(r_i)/\tau)$ over a radius grid, $m_{imm}$ the
    grasp margin restricted to the vertex (two-constraint) candidates.
``grasp-range``
    the length $r_{hi} - r_{lo}$ of the longest interval of object radii *all* of which are
    grasped, inside the search window $[r_{min}, r_{max}]$ of ``search`` (an end that reaches
    the window's edge stays there, so with a design that grasps at $r_{min}$ this is
    "maximize $r_{hi}$ with $r_{lo} = r_{min}$ fixed"). Both ends are roots of the grasp
    margin, located like $r^*$ (scan, then bracket refinement next to the interval) and
    differentiated the same way: $\mathrm{d}r_{hi}/\mathrm{d}\xi - \mathrm{d}r_{lo}/\mathrm{d}\xi$,
    each $-m_\xi/m_r$ at its root (:func:`grasp_interval`).
``mean-log-qk``
    the mean of $\log Q_k$ over a radius distribution, uniform on $[a, b]$ (``dist = (a, b, n)``,
    midpoint rule with n nodes). A failed radius scores ``log_floor + penalty * m`` (m < 0)
    and a grasped one $\max(\log Q_k, \text{log\_floor})$ (det K_g -> 0 at a fold, so the
    floor keeps the value finite and continuous there); the gradient is the mean of the
    pointwise gradients (no boundary term where a node changes outcome: the value jumps there).
``min-mu`` (the friction model; derivative-free)
    the smallest friction coefficient at which every radius of ``radii`` is held
    (:func:`gripdesign.drivers.pad.smallest_mu`), minimized by the compass search of :mod:`.search`.
``robust-success``, ``robust-immobilized``
    the probability that a grasp succeeds (is immobilized) under the Gaussian tolerances
    ``tol`` (:mod:`gripdesign.drivers.robust`), at the radii ``radii`` (mean over them): the
    Monte-Carlo mean of $\sigma(m(\tilde\xi_j, \tilde r_j)/\tau)$ over ``samples`` fixed draws
    (common random numbers, ``seed``), a smooth estimate of the fraction of samples
    grasped that :func:`gripdesign.drivers.robust.robustness` counts exactly.

A weighted sum of objectives is accepted everywhere an objective is (``"max-radius:1,
stiffness:10"``). Where a design does not grasp, ``stiffness`` and ``holding`` are
replaced by ``penalty * m`` (negative, with the margin's gradient pointing back to the
feasible set). Every objective treats a fragile grasp as a failure unless ``include_fragile``
(``--include-fragile``): without that, ``stiffness`` would climb into the pole windows, where
Q_k is 10^2-10^5 times the ordinary value.

The optimizer (:func:`optimize`) works on the box-normalized variables
$u = (x - lo)/(hi - lo) \in [0, 1]$, runs an optax optimizer (Adam by default) on
many starts at once (``vmap`` over the starts), projects back onto the box after every
step, logs the objective and the projected-gradient norm per step, stops when every
start has converged, and reports the best design seen (objectives with cliffs make the
last iterate not always the best).

The package reads as the stages of an optimization:

- :mod:`.radius`: the study model's grasp margin and the radius searches (``max-radius``,
  ``max-radius-any``, ``grasp-range``) with their implicit derivatives;
- :mod:`.objectives`: :class:`Objective` and the study model's point, range and robust objectives;
- :mod:`.model_objectives`: the objectives of a model other than the study's, through its
  ``point`` and ``analyze`` (the complete model's ``max-radius``, ``stiffness``, ``holding``,
  ``immobilized-range``);
- :mod:`.registry`: which evaluator serves each (model, objective), and :func:`evaluate`;
- :mod:`.checks`: the variables, their boxes and every argument check;
- :mod:`.loop`: :func:`optimize`, the projected multi-start ascent;
- :mod:`.report`: :class:`OptimizeResult` and the dense check of the optima.
"""

from __future__ import annotations

from gripdesign.drivers.metrics import VERIFY_STEP as VERIFY_STEP
from gripdesign.drivers.optimize.radius import CHUNK as CHUNK
from gripdesign.drivers.optimize.radius import GraspInterval as GraspInterval
from gripdesign.drivers.optimize.radius import RadiusSearch as RadiusSearch
from gripdesign.drivers.optimize.radius import candidate_margins as candidate_margins
from gripdesign.drivers.optimize.radius import chunked as chunked
from gripdesign.drivers.optimize.radius import grasp_interval as grasp_interval
from gripdesign.drivers.optimize.radius import grasp_margin as grasp_margin
from gripdesign.drivers.optimize.radius import max_radius as max_radius
from gripdesign.drivers.optimize.radius import max_radius_any as max_radius_any
from gripdesign.drivers.optimize.objectives import OBJECTIVES as OBJECTIVES
from gripdesign.drivers.optimize.objectives import STUDY_EVALUATORS as STUDY_EVALUATORS
from gripdesign.drivers.optimize.objectives import Objective as Objective
from gripdesign.drivers.optimize.objectives import dist_nodes as dist_nodes
from gripdesign.drivers.optimize.objectives import parse_objective as parse_objective
from gripdesign.drivers.optimize.objectives import point_objective_fn as point_objective_fn
from gripdesign.drivers.optimize.model_objectives import FD_BRACKET as FD_BRACKET
from gripdesign.drivers.optimize.model_objectives import FD_ROUNDS as FD_ROUNDS
from gripdesign.drivers.optimize.model_objectives import FD_STEP as FD_STEP
from gripdesign.drivers.optimize.model_objectives import MODEL_EVALUATORS as MODEL_EVALUATORS
from gripdesign.drivers.optimize.model_objectives import MODEL_POINT_COLUMNS as MODEL_POINT_COLUMNS
from gripdesign.drivers.optimize.model_objectives import model_max_radius as model_max_radius
from gripdesign.drivers.optimize.registry import EVALUATORS as EVALUATORS
from gripdesign.drivers.optimize.registry import check_model as check_model
from gripdesign.drivers.optimize.registry import evaluate as evaluate
from gripdesign.drivers.optimize.registry import register_objective as register_objective
from gripdesign.drivers.optimize.checks import DEFAULT_BOUNDS as DEFAULT_BOUNDS
from gripdesign.drivers.optimize.checks import MAX_DIST_NODES as MAX_DIST_NODES
from gripdesign.drivers.optimize.checks import MAX_SAMPLES as MAX_SAMPLES
from gripdesign.drivers.optimize.checks import MAX_SCAN_RADII as MAX_SCAN_RADII
from gripdesign.drivers.optimize.checks import MAX_STARTS as MAX_STARTS
from gripdesign.drivers.optimize.checks import MAX_VERIFY_RADII as MAX_VERIFY_RADII
from gripdesign.drivers.optimize.checks import VARIABLES as VARIABLES
from gripdesign.drivers.optimize.checks import check_dist as check_dist
from gripdesign.drivers.optimize.checks import check_positive_int as check_positive_int
from gripdesign.drivers.optimize.checks import check_profile_box as check_profile_box
from gripdesign.drivers.optimize.checks import check_radii as check_radii
from gripdesign.drivers.optimize.checks import make_optimizer as make_optimizer
from gripdesign.drivers.optimize.checks import parse_bounds as parse_bounds
from gripdesign.drivers.optimize.checks import parse_vary as parse_vary
from gripdesign.drivers.optimize.report import OptimizeResult as OptimizeResult
from gripdesign.drivers.optimize.report import verified_best as verified_best
from gripdesign.drivers.optimize.search import SEARCH_OBJECTIVES as SEARCH_OBJECTIVES
from gripdesign.drivers.optimize.search import compass_optimize as compass_optimize
from gripdesign.drivers.optimize.search import is_search_objective as is_search_objective
from gripdesign.drivers.optimize.search import register_search_objective as register_search_objective
from gripdesign.drivers.optimize.loop import optimize as optimize
