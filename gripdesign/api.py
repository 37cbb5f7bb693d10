"""The package's public API and its one-time setup (imported by ``gripdesign/__init__.py``).

Importing it (after ``gripdesign/__init__.py`` has tuned XLA's CPU compiler flags) turns on
``jax_enable_x64`` and the persistent compilation cache, then imports every public name. The
package imports it at once, except in the command line's client process, which asks a warm
server first and needs none of this when it answers (``gripdesign/__init__.py``).
"""
import jax as _jax  # after gripdesign/__init__.py has tuned XLA's flags

_jax.config.update("jax_enable_x64", True)

from gripdesign.runtime.cache import enable_compilation_cache as _enable_compilation_cache  # noqa: E402

_enable_compilation_cache()  # persistent XLA cache, before anything compiles (GRIPDESIGN_CACHE=0: off)

from gripdesign.models.protocol import GraspModel as GraspModel  # noqa: E402
from gripdesign.models.protocol import get_model as get_model  # noqa: E402
from gripdesign.models.protocol import model_names as model_names  # noqa: E402
from gripdesign.models.protocol import register_model as register_model  # noqa: E402
from gripdesign.models import COMPLETE as COMPLETE  # noqa: E402
from gripdesign.models import STUDY as STUDY  # noqa: E402
from gripdesign.models import CompleteModel as CompleteModel  # noqa: E402
from gripdesign.models import FRICTION as FRICTION  # noqa: E402
from gripdesign.models import FrictionModel as FrictionModel  # noqa: E402
from gripdesign.models.friction.analysis import analyze_friction as analyze_friction  # noqa: E402
from gripdesign.models.friction.pipeline import analyze_friction_point as analyze_friction_point  # noqa: E402
from gripdesign.models.friction.gradients import REST_GRADIENTS as REST_GRADIENTS, RestGradient as RestGradient  # noqa: E402
from gripdesign.models import StudyModel as StudyModel  # noqa: E402
from gripdesign.models.study.analysis import Analysis as Analysis  # noqa: E402
from gripdesign.models.study.analysis import analyze as analyze  # noqa: E402
from gripdesign.models.study.analysis import analyze_point as analyze_point  # noqa: E402
from gripdesign.models.study.analysis import FRAGILE_MARGIN as FRAGILE_MARGIN  # noqa: E402
from gripdesign.models.study.analysis import is_fragile as is_fragile  # noqa: E402
from gripdesign.models.study.analysis import link_end_distances as link_end_distances  # noqa: E402
from gripdesign.drivers.metrics import FRAGILE_WINDOW as FRAGILE_WINDOW  # noqa: E402
from gripdesign.drivers.metrics import Verification as Verification  # noqa: E402
from gripdesign.drivers.metrics import verify_many as verify_many  # noqa: E402
from gripdesign.drivers.metrics import verify_radii as verify_radii  # noqa: E402
from gripdesign.drivers.optimize import RadiusSearch as RadiusSearch  # noqa: E402
from gripdesign.drivers.optimize import dist_nodes as dist_nodes  # noqa: E402
from gripdesign.drivers.optimize import grasp_interval as grasp_interval  # noqa: E402
from gripdesign.drivers.optimize import optimize as optimize  # noqa: E402
from gripdesign.drivers.optimize import register_objective as register_objective  # noqa: E402
from gripdesign.drivers.optimize import register_search_objective as register_search_objective  # noqa: E402
from gripdesign.drivers.pad import PAD_STATUSES as PAD_STATUSES  # noqa: E402
from gripdesign.drivers.pad import PadStatus as PadStatus  # noqa: E402
from gripdesign.drivers.pad import SmallestMu as SmallestMu  # noqa: E402
from gripdesign.drivers.pad import pad_map as pad_map  # noqa: E402
from gripdesign.drivers.pad import smallest_mu as smallest_mu  # noqa: E402
from gripdesign.explore.explorer import Explorer as Explorer  # noqa: E402
from gripdesign.plots import draw_grasp as draw_grasp  # noqa: E402
from gripdesign.drivers.sweep import grasp_range as grasp_range  # noqa: E402
from gripdesign.drivers.sweep import immobilized_range as immobilized_range  # noqa: E402
from gripdesign.drivers.sweep import sweep as sweep  # noqa: E402
from gripdesign.models.complete.analysis import CONSTRAINT_NAMES as CONSTRAINT_NAMES  # noqa: E402
from gripdesign.models.complete.analysis import CompleteAnalysis as CompleteAnalysis  # noqa: E402
from gripdesign.models.complete.shape_analysis import ShapeAnalysis as ShapeAnalysis  # noqa: E402
from gripdesign.models.complete.analysis import CompleteEquilibria as CompleteEquilibria  # noqa: E402
from gripdesign.models.complete.analysis import CompleteOptions as CompleteOptions  # noqa: E402
from gripdesign.models.complete.analysis import acquisition_region as acquisition_region  # noqa: E402
from gripdesign.models.complete.analysis import analyze_complete as analyze_complete  # noqa: E402
from gripdesign.models.complete.analysis import analyze_complete_point as analyze_complete_point  # noqa: E402
from gripdesign.models.complete.analysis import closing as closing  # noqa: E402
from gripdesign.models.complete.analysis import contact_mode as contact_mode  # noqa: E402
from gripdesign.models.complete.analysis import grasp_stiffness as grasp_stiffness  # noqa: E402
from gripdesign.models.complete.analysis import kkt_residual as kkt_residual  # noqa: E402
from gripdesign.plots import plot_acquisition as plot_acquisition  # noqa: E402
from gripdesign.design import NO_STOP as NO_STOP  # noqa: E402
from gripdesign.design import Design as Design  # noqa: E402
from gripdesign.design import Finger as Finger  # noqa: E402
from gripdesign.design import finger as finger  # noqa: E402
from gripdesign.design import is_symmetric as is_symmetric  # noqa: E402
from gripdesign.design import validate as validate  # noqa: E402
from gripdesign.codes import ACTIVE_SET_NAMES as ACTIVE_SET_NAMES  # noqa: E402
from gripdesign.codes import COMPLETE_OUTCOMES as COMPLETE_OUTCOMES  # noqa: E402
from gripdesign.codes import CLOSING_STATUSES as CLOSING_STATUSES  # noqa: E402
from gripdesign.codes import ActiveSet as ActiveSet  # noqa: E402
from gripdesign.codes import CandidateStatus as CandidateStatus  # noqa: E402
from gripdesign.codes import ClosingStatus as ClosingStatus  # noqa: E402
from gripdesign.codes import ContactEnd as ContactEnd  # noqa: E402
from gripdesign.codes import Outcome as Outcome  # noqa: E402
from gripdesign.codes import Status as Status  # noqa: E402
from gripdesign.codes import CANDIDATE_STATUSES as CANDIDATE_STATUSES  # noqa: E402
from gripdesign.codes import HOLDING_DIRECTIONS as HOLDING_DIRECTIONS  # noqa: E402
from gripdesign.codes import OUTCOMES as OUTCOMES  # noqa: E402
from gripdesign.codes import STATUSES as STATUSES  # noqa: E402
from gripdesign.models.study.equilibria import Equilibria as Equilibria  # noqa: E402
from gripdesign.models.study.equilibria import SolverOptions as SolverOptions  # noqa: E402
from gripdesign.models.study.equilibria import equilibria as equilibria  # noqa: E402
from gripdesign.models.study.equilibria import residual as residual  # noqa: E402
from gripdesign.objects import Box as Box  # noqa: E402
from gripdesign.objects import Contact as Contact  # noqa: E402
from gripdesign.objects import Disc as Disc  # noqa: E402
from gripdesign.objects import Ellipse as Ellipse  # noqa: E402
from gripdesign.objects import Polygon as Polygon  # noqa: E402
from gripdesign.objects import as_object as as_object  # noqa: E402
from gripdesign.objects import capsule_contact as capsule_contact  # noqa: E402
from gripdesign.objects import outline as object_outline  # noqa: E402
from gripdesign.objects import capsule_features as capsule_features  # noqa: E402
from gripdesign.objects import palm_contact as palm_contact  # noqa: E402
from gripdesign.objects import palm_features as palm_features  # noqa: E402
from gripdesign.objects import validate_object as validate_object  # noqa: E402
from gripdesign.geometry import HandGeometry as HandGeometry  # noqa: E402
from gripdesign.geometry import contacts_on_links as contacts_on_links  # noqa: E402
from gripdesign.geometry import fingers_collide as fingers_collide  # noqa: E402
from gripdesign.geometry import hand_geometry as hand_geometry  # noqa: E402
from gripdesign.geometry import link_lengths as link_lengths  # noqa: E402
from gripdesign.drivers.robust import Robustness as Robustness  # noqa: E402
from gripdesign.drivers.robust import Tolerance as Tolerance  # noqa: E402
from gripdesign.drivers.robust import robustness as robustness  # noqa: E402
from gripdesign.statics import net_force as net_force  # noqa: E402
from gripdesign.statics import potential as potential  # noqa: E402
from gripdesign.statics import potential_of_angles as potential_of_angles  # noqa: E402
from gripdesign.statics import stiffness as stiffness  # noqa: E402
from gripdesign.statics import distal_potential as distal_potential  # noqa: E402
from gripdesign.statics import tendon_forces as tendon_forces  # noqa: E402
from gripdesign.statics import torque_ratio as torque_ratio  # noqa: E402
from gripdesign.dynamics.params import Dynamics as Dynamics  # noqa: E402
from gripdesign.dynamics.export import to_mjcf as to_mjcf  # noqa: E402
from gripdesign.dynamics.closing import CLOSING_OUTCOMES as CLOSING_OUTCOMES  # noqa: E402
from gripdesign.dynamics.closing import ClosingOutcome as ClosingOutcome  # noqa: E402
from gripdesign.dynamics.closing import DynamicClosing as DynamicClosing  # noqa: E402
from gripdesign.dynamics.closing import RestCriteria as RestCriteria  # noqa: E402
from gripdesign.dynamics.closing import simulate_closing as simulate_closing  # noqa: E402
from gripdesign.dynamics.safe import SAFE_STATUSES as SAFE_STATUSES  # noqa: E402
from gripdesign.dynamics.safe import SafeClosing as SafeClosing  # noqa: E402
from gripdesign.dynamics.safe import SafeStatus as SafeStatus  # noqa: E402
from gripdesign.dynamics.safe import safe_closing as safe_closing  # noqa: E402


__all__ = sorted(n for n in dir() if not n.startswith("_"))
