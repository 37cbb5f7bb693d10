"""The package's public API and its one-time setup (imported by ``gripdesign/__init__.py``).

Importing it (after ``gripdesign/__init__.py`` has tuned XLA's CPU compiler flags) turns on
``jax_enable_x64`` and the persistent compilation cache, then imports every public name. The
package imports it at once, except in the command line's client process, which asks a warm
server first and needs none of this when it answers (``gripdesign/__init__.py``).
"""
import jax as _jax  # after gripdesign/__init__.py has tuned XLA's flags

_jax.config.update("jax_enable_x64", True)

from ._cache import enable_compilation_cache as _enable_compilation_cache  # noqa: E402

_enable_compilation_cache()  # persistent XLA cache, before anything compiles (GRIPDESIGN_CACHE=0: off)

from ._model import GraspModel as GraspModel  # noqa: E402
from ._model import get_model as get_model  # noqa: E402
from ._model import model_names as model_names  # noqa: E402
from ._model import register_model as register_model  # noqa: E402
from .models import COMPLETE as COMPLETE  # noqa: E402
from .models import STUDY as STUDY  # noqa: E402
from .models import CompleteModel as CompleteModel  # noqa: E402
from .models import StudyModel as StudyModel  # noqa: E402
from ._analyze import Analysis as Analysis  # noqa: E402
from ._analyze import analyze as analyze  # noqa: E402
from ._analyze import analyze_point as analyze_point  # noqa: E402
from ._analyze import FRAGILE_MARGIN as FRAGILE_MARGIN  # noqa: E402
from ._analyze import is_fragile as is_fragile  # noqa: E402
from ._analyze import link_end_distances as link_end_distances  # noqa: E402
from ._metrics import FRAGILE_WINDOW as FRAGILE_WINDOW  # noqa: E402
from ._metrics import Verification as Verification  # noqa: E402
from ._metrics import verify_many as verify_many  # noqa: E402
from ._metrics import verify_radii as verify_radii  # noqa: E402
from ._optimize import RadiusSearch as RadiusSearch  # noqa: E402
from ._optimize import dist_nodes as dist_nodes  # noqa: E402
from ._optimize import grasp_interval as grasp_interval  # noqa: E402
from ._optimize import optimize as optimize  # noqa: E402
from ._optimize import register_objective as register_objective  # noqa: E402
from ._explore import Explorer as Explorer  # noqa: E402
from ._plots import draw_grasp as draw_grasp  # noqa: E402
from ._sweep import grasp_range as grasp_range  # noqa: E402
from ._sweep import immobilized_range as immobilized_range  # noqa: E402
from ._sweep import sweep as sweep  # noqa: E402
from ._complete import CONSTRAINT_NAMES as CONSTRAINT_NAMES  # noqa: E402
from ._complete import CompleteAnalysis as CompleteAnalysis  # noqa: E402
from ._complete import CompleteEquilibria as CompleteEquilibria  # noqa: E402
from ._complete import CompleteOptions as CompleteOptions  # noqa: E402
from ._complete import acquisition_region as acquisition_region  # noqa: E402
from ._complete import analyze_complete as analyze_complete  # noqa: E402
from ._complete import analyze_complete_point as analyze_complete_point  # noqa: E402
from ._complete import closing as closing  # noqa: E402
from ._complete import contact_mode as contact_mode  # noqa: E402
from ._complete import grasp_stiffness as grasp_stiffness  # noqa: E402
from ._complete import kkt_residual as kkt_residual  # noqa: E402
from ._plots import plot_acquisition as plot_acquisition  # noqa: E402
from ._design import NO_STOP as NO_STOP  # noqa: E402
from ._design import Design as Design  # noqa: E402
from ._design import Finger as Finger  # noqa: E402
from ._design import finger as finger  # noqa: E402
from ._design import is_symmetric as is_symmetric  # noqa: E402
from ._design import validate as validate  # noqa: E402
from .codes import ACTIVE_SET_NAMES as ACTIVE_SET_NAMES  # noqa: E402
from .codes import COMPLETE_OUTCOMES as COMPLETE_OUTCOMES  # noqa: E402
from .codes import CLOSING_STATUSES as CLOSING_STATUSES  # noqa: E402
from .codes import ActiveSet as ActiveSet  # noqa: E402
from .codes import CandidateStatus as CandidateStatus  # noqa: E402
from .codes import ClosingStatus as ClosingStatus  # noqa: E402
from .codes import ContactEnd as ContactEnd  # noqa: E402
from .codes import Outcome as Outcome  # noqa: E402
from .codes import Status as Status  # noqa: E402
from .codes import CANDIDATE_STATUSES as CANDIDATE_STATUSES  # noqa: E402
from .codes import HOLDING_DIRECTIONS as HOLDING_DIRECTIONS  # noqa: E402
from .codes import OUTCOMES as OUTCOMES  # noqa: E402
from .codes import STATUSES as STATUSES  # noqa: E402
from ._equilibrium import Equilibria as Equilibria  # noqa: E402
from ._equilibrium import SolverOptions as SolverOptions  # noqa: E402
from ._equilibrium import equilibria as equilibria  # noqa: E402
from ._equilibrium import residual as residual  # noqa: E402
from ._geometry import HandGeometry as HandGeometry  # noqa: E402
from ._geometry import contacts_on_links as contacts_on_links  # noqa: E402
from ._geometry import fingers_collide as fingers_collide  # noqa: E402
from ._geometry import hand_geometry as hand_geometry  # noqa: E402
from ._geometry import link_lengths as link_lengths  # noqa: E402
from ._robust import Robustness as Robustness  # noqa: E402
from ._robust import Tolerance as Tolerance  # noqa: E402
from ._robust import robustness as robustness  # noqa: E402
from ._statics import net_force as net_force  # noqa: E402
from ._statics import potential as potential  # noqa: E402
from ._statics import potential_of_angles as potential_of_angles  # noqa: E402
from ._statics import stiffness as stiffness  # noqa: E402
from ._statics import distal_potential as distal_potential  # noqa: E402
from ._statics import tendon_forces as tendon_forces  # noqa: E402
from ._statics import torque_ratio as torque_ratio  # noqa: E402


__all__ = sorted(n for n in dir() if not n.startswith("_"))
