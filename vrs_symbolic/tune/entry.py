"""``tune()``: the library's one call for a tuning, nominal or robust (``vrs tune`` in Python).

Apart from :mod:`.tuner` so that the tuner and the robust tuning (:mod:`.robust`, which builds on
the tuner's set-up) do not import each other: this module picks one and runs it.
"""

from __future__ import annotations

from vrs_symbolic.tune import core
from vrs_symbolic.tune.objective import ObjectiveSpec
from vrs_symbolic.tune.robust import prepare_robust_tuning
from vrs_symbolic.tune.tuner import DEFAULT_PARAMS, TuneResult, check_tuning_budget, prepare_tuning, run_tuning

__all__ = ["tune"]


def tune(scenarios, params=DEFAULT_PARAMS, *, method: str | None = None, gains=None, seeds=None, bounds=None,
         spec: ObjectiveSpec | None = None, speed_quantile: float = 1.0, speed_margin: float = 0.02,
         omega_r_max: float = 1.0, backend: str = "compiled", robust=None, **run_kwargs) -> TuneResult:
    """Tune module gains for some scenarios: :func:`~vrs_symbolic.tune.tuner.prepare_tuning` (or the
    robust set-up), then :func:`~vrs_symbolic.tune.tuner.run_tuning`.

    The objective runs through the same CasADi loop Functions as the simulator; the gains are
    constrained to keep the sampled kinematic loop stable at each scenario's control rate and
    reference speeds (``vrs verify``'s condition).

    Parameters
    ----------
    scenarios : sequence of str
        Training scenarios (coordinated motion, e.g. ``["fig9", "fig10"]``).
    params : str or sequence of str, default ("K_x", "K_y", "K_th")
        The :class:`~vrs_symbolic.params.ModuleGains` names to tune.
    method : {"ipopt", "cma"}, optional
        Gradient-based through the simulation, or gradient-free CMA-ES (default ipopt; with
        ``robust``, CMA-ES, the only method there).
    gains : GainSet or str, optional
        Initial gains and everything not tuned (default: the first scenario's gain set).
    seeds : sequence of int, optional
        Noise seeds for scenarios with noise (default: each scenario's own).
    bounds : str or mapping, optional
        Bounds of the tuned gains (:func:`~vrs_symbolic.tune.tuner.parse_bounds`).
    spec : ObjectiveSpec, optional
        The objective: horizon, settle time, weights, loss (default ``ObjectiveSpec()``).
    speed_quantile, speed_margin, omega_r_max : float
        Where the stability constraint is imposed (:func:`~vrs_symbolic.tune.tuner.prepare_tuning`).
    backend : {"compiled", "vm"}, default "compiled"
        Evaluate the Functions compiled or on the CasADi virtual machine.
    robust : RobustSpec, optional
        Robust tuning over the trials of a campaign (``vrs_symbolic.tune.robust``, ``vrs tune
        --robust``): one scenario; ``seeds`` and ``backend`` do not apply.
    **run_kwargs
        Passed to :func:`~vrs_symbolic.tune.tuner.run_tuning`: ``max_iter``, ``time_limit_s``, ``out`` (write the gain
        file), ``heldout``, ``progress``, ``seed`` ...

    Returns
    -------
    TuneResult
        The tuned gains (``result.gains``, with provenance), the optimisation record and exact
        re-simulations with the initial and the tuned gains.
    """
    method = method if method is not None else ("cma" if robust is not None else "ipopt")
    if method not in core.METHODS:
        raise ValueError(f"method: expected one of {core.METHODS}, got {method!r}")
    check_tuning_budget(**{k: run_kwargs.get(k) for k in ("max_iter", "time_limit_s", "popsize")})  # before the setup
    if robust is not None:
        names = [scenarios] if isinstance(scenarios, str) else list(scenarios or [])
        if len(names) != 1 or seeds is not None:
            raise ValueError(f"robust: expected one scenario and no seeds (each trial's noise seed is drawn), got "
                             f"scenarios {names!r}, seeds {seeds!r}")
        if core.STRATEGIES[method].gradients:
            raise ValueError(f"method: the robust objective is optimised by CMA-ES; expected 'cma', got {method!r}")
        setup = prepare_robust_tuning(names[0], params, robust=robust, gains=gains, bounds=bounds, spec=spec,
                                      speed_quantile=speed_quantile, speed_margin=speed_margin,
                                      omega_r_max=omega_r_max)
        return run_tuning(setup, method=method, **run_kwargs)
    setup = prepare_tuning(scenarios, params, gains=gains, seeds=seeds, bounds=bounds, spec=spec,
                           speed_quantile=speed_quantile, speed_margin=speed_margin, omega_r_max=omega_r_max,
                           backend=backend, gradients=core.STRATEGIES[method].gradients)
    return run_tuning(setup, method=method, **run_kwargs)
