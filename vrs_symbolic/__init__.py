"""vrs-symbolic: virtual-rigid-structure coordinated control, as CasADi expressions.

Layers (one direction of dependency, symbolic <- numeric <- export):

* ``vrs_symbolic.symbolic``: CasADi expressions and ``casadi.Function`` builders, one per
  equation of Wei et al. (2024), no numbers baked in.
* numeric: ``paths``, ``formation``, ``params``, ``sim``, ``metrics``, ``verify``, ``tune``.
* export: ``codegen``, ``report``, ``animate``, ``cli``.

The public API is :data:`__all__`: every name in it is importable from ``vrs_symbolic``
(``from vrs_symbolic import simulate, generate_bundle``) and documented in the API reference.
``verify`` and ``tune`` in it are the subpackages, whose main functions share their names
(``from vrs_symbolic.verify import verify``, ``from vrs_symbolic.tune import tune``): a
function of the same name at the top would be replaced by the subpackage as soon as anything
imported it. Names load on first use, so ``import vrs_symbolic`` (and ``vrs --help``) stays
light. Everything else is reachable through its module and may change between versions.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module that defines it (None: the name is a subpackage)
_API = {
    # inputs: scenarios, formations, gain sets, paths, what ships
    "Scenario": "vrs_symbolic.scenarios",
    "load_scenario": "vrs_symbolic.scenarios",
    "Formation": "vrs_symbolic.formation",
    "load_formation": "vrs_symbolic.formation",
    "GainSet": "vrs_symbolic.params",
    "PursuitGains": "vrs_symbolic.params",
    "ModuleGains": "vrs_symbolic.params",
    "load_gains": "vrs_symbolic.params",
    "save_gains": "vrs_symbolic.params",
    "ParamError": "vrs_symbolic.params",
    "Path": "vrs_symbolic.paths",
    "PathError": "vrs_symbolic.paths",
    "shipped": "vrs_symbolic.catalog",
    # simulation and its outputs
    "simulate": "vrs_symbolic.sim",
    "SimResult": "vrs_symbolic.sim",
    "RunPlan": "vrs_symbolic.sim",
    "plan_run": "vrs_symbolic.sim",
    "run_plan": "vrs_symbolic.sim",
    "duration_to_path_end": "vrs_symbolic.sim",
    "compute_metrics": "vrs_symbolic.metrics",
    "write_outputs": "vrs_symbolic.runner",
    "plot_result": "vrs_symbolic.plots",
    "animate_run": "vrs_symbolic.animate",
    # stability at the control rate (the subpackage; its function verify)
    "verify": None,
    "VerificationResult": "vrs_symbolic.verify",
    "OperatingRegion": "vrs_symbolic.verify",
    "max_stable_reference_speed": "vrs_symbolic.verify",
    # tuning (the subpackage; its function tune)
    "tune": None,
    "TuneResult": "vrs_symbolic.tune",
    "gain_landscape": "vrs_symbolic.tune.landscape",
    # C export
    "generate_bundle": "vrs_symbolic.codegen",
    "BundleConfig": "vrs_symbolic.codegen",
    "Bundle": "vrs_symbolic.codegen",
    "run_check": "vrs_symbolic.codegen",
    # the paper reproduced
    "reproduce": "vrs_symbolic.report",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = _API[name]
    value = importlib.import_module(f"{__name__}.{name}") if module is None else getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
