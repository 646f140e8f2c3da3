"""railjax: quasi-static curving of a rail vehicle (Nejlaoui et al. 2009), vectorised with JAX."""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._consistent import ForceBalance as ForceBalance  # noqa: E402
from ._consistent import force_balance as force_balance  # noqa: E402
from ._contact_mechanics import contact_parameters as contact_parameters  # noqa: E402
from ._contact_mechanics import creep_coefficients as creep_coefficients  # noqa: E402
from ._contact_mechanics import hertz_contact as hertz_contact  # noqa: E402
from ._contact_mechanics import kalker_coefficients as kalker_coefficients  # noqa: E402
from ._domain import DOMAIN_CHECKS as DOMAIN_CHECKS  # noqa: E402
from ._domain import domain_flags as domain_flags  # noqa: E402
from ._domain import domain_warnings as domain_warnings  # noqa: E402
from ._monte_carlo import MonteCarloResult as MonteCarloResult  # noqa: E402
from ._monte_carlo import monte_carlo as monte_carlo  # noqa: E402
from ._objectives import OBJECTIVES as OBJECTIVES  # noqa: E402
from ._objectives import Criterion as Criterion  # noqa: E402
from ._objectives import NadalPenalty as NadalPenalty  # noqa: E402
from ._objectives import WeightedSum as WeightedSum  # noqa: E402
from ._objectives import named_objective as named_objective  # noqa: E402
from ._params import PARAMETERS as PARAMETERS  # noqa: E402
from ._params import Params as Params  # noqa: E402
from ._params import check_params as check_params  # noqa: E402
from ._params import parameter_info as parameter_info  # noqa: E402
from ._plot_mc import plot_monte_carlo as plot_monte_carlo  # noqa: E402
from ._plot_sweep import plot_sweep as plot_sweep  # noqa: E402
from ._plot_sweep import safe_speed as safe_speed  # noqa: E402
from ._plot_tune import plot_front as plot_front  # noqa: E402
from ._plot_tune import plot_history as plot_history  # noqa: E402
from ._residual import residual as residual  # noqa: E402
from ._sensitivity import SensitivityResult as SensitivityResult  # noqa: E402
from ._sensitivity import sensitivity as sensitivity  # noqa: E402
from ._sensitivity import sobol_indices as sobol_indices  # noqa: E402
from ._solution import Solution as Solution  # noqa: E402
from ._solve import solve as solve  # noqa: E402
from ._solver import Status as Status  # noqa: E402
from ._sweep import SweepResult as SweepResult  # noqa: E402
from ._sweep import sweep as sweep  # noqa: E402
from ._tables import read_sweep as read_sweep  # noqa: E402
from ._tables import write_sweep as write_sweep  # noqa: E402
from ._tolerances import Tolerance as Tolerance  # noqa: E402
from ._tolerances import default_tolerances as default_tolerances  # noqa: E402
from ._tolerances import read_tolerances as read_tolerances  # noqa: E402
from ._tune import TradeOff as TradeOff  # noqa: E402
from ._tune import TuneResult as TuneResult  # noqa: E402
from ._tune import trade_off as trade_off  # noqa: E402
from ._tune import tune as tune  # noqa: E402
