"""The one table that links ``vrs`` options to the library arguments they set.

An option listed here passes its value (after at most a change of representation, such as
``0`` for None) to one library argument: a function parameter or a dataclass field. Its
argparse default is *read* from that argument's default, so the command line and the library
cannot drift apart (``tests/test_cli_structure.py`` checks every entry against the parsers).
The same table lets :func:`vrs_symbolic.cli.main` name the option instead of the argument when
a library error starts with the argument's name and the option was given (``settle_s: ...``
becomes ``--settle: ...``).

The targets are import strings, resolved only when asked for, so that reading the table for
one command does not import the libraries of the others.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from dataclasses import dataclass
from typing import Any

__all__ = ["LibraryArgument", "OPTIONS", "library_default", "defaults_for", "argument_flags"]


@dataclass(frozen=True)
class LibraryArgument:
    """A command-line option and the library argument it is passed to.

    Parameters
    ----------
    flag : str
        The option, e.g. ``"--settle"``.
    target : str
        ``"package.module:Name"`` of the function or dataclass that takes the argument
        (``Name`` may be dotted: ``"vrs_symbolic.paths:Path.from_csv"``).
    argument : str
        The parameter or field name, e.g. ``"settle_s"``.
    negated : bool
        A ``--no-...`` switch: the option's default False stands for the argument's True.
    shares_default : bool
        False for an argument without a default of the same meaning (a required one, say):
        the entry then only names the option in error messages.
    """

    flag: str
    target: str
    argument: str
    negated: bool = False
    shares_default: bool = True

    @property
    def dest(self) -> str:
        """The attribute argparse stores the option under."""
        return self.flag.lstrip("-").replace("-", "_")


_link = LibraryArgument  # a short name for the table below


_SIM = "vrs_symbolic.sim:simulate"
_FROM_CSV = "vrs_symbolic.paths:Path.from_csv"
_REPRODUCE = "vrs_symbolic.report:reproduce"
_DERIVATION_ITEMS = "vrs_symbolic.derive:derivation_items"
_BUNDLE_CONFIG = "vrs_symbolic.codegen.bundle:BundleConfig"
_EXPORT_OPTIONS = "vrs_symbolic.codegen.functions:ExportOptions"
_RUN_CHECK = "vrs_symbolic.codegen.check:run_check"
_SPEC = "vrs_symbolic.tune.objective:ObjectiveSpec"
_PREPARE = "vrs_symbolic.tune.tuner:prepare_tuning"
_RUN_TUNING = "vrs_symbolic.tune.tuner:run_tuning"
_ROBUST = "vrs_symbolic.tune.robust:RobustSpec"
_LANDSCAPE = "vrs_symbolic.tune.landscape:gain_landscape"
_VERIFY = "vrs_symbolic.verify:verify"
_CAMPAIGN_SPEC = "vrs_symbolic.campaign.trials:CampaignSpec"
_RUN_CAMPAIGN = "vrs_symbolic.campaign.runner:run_campaign"
_REGION = "vrs_symbolic.verify:OperatingRegion"

#: command -> the options of that command that set a library argument
OPTIONS: dict[str, tuple[LibraryArgument, ...]] = {
    "list": (),  # no option with a library default
    "plan": (
        _link("--margin", "vrs_symbolic.schedule.planner:PlannerSettings", "margin_m"),
        _link("--station-ds", "vrs_symbolic.schedule.planner:PlannerSettings", "station_ds_m"),
        _link("--transition", "vrs_symbolic.schedule.planner:PlannerSettings", "transition_m"),
    ),
    "animate": (
        # --out is the folder of animation.gif (the CLI's own); --file the GIF, animate_run(out=)
        _link("--file", "vrs_symbolic.animate:animate_run", "out"),
        _link("--frames", "vrs_symbolic.animate:animate_run", "max_frames"),
        _link("--fps", "vrs_symbolic.animate:animate_run", "fps"),
        _link("--dpi", "vrs_symbolic.animate:animate_run", "dpi"),
    ),
    "simulate": (
        _link("--path", _SIM, "path"),
        _link("--scale", _FROM_CSV, "scale"),
        _link("--closed", _FROM_CSV, "closed"),
        _link("--gains", _SIM, "gains"),
        _link("--formation", _SIM, "formation"),
        _link("--seed", _SIM, "seed"),
        _link("--rate", _SIM, "control_rate_hz"),
        _link("--plant-rate", _SIM, "plant_rate_hz"),
        _link("--duration", _SIM, "duration_s"),
        _link("--links", _SIM, "links"),
        _link("--admittance", _SIM, "admittance"),
        _link("--law", _SIM, "law"),
        _link("--out", "vrs_symbolic.runner:write_outputs", "out_dir", shares_default=False),
        _link("--no-plots", "vrs_symbolic.runner:write_outputs", "plots", negated=True),
        _link("--campaign", "vrs_symbolic.campaign.replay:replay_trial", "campaign_dir", shares_default=False),
        _link("--trial", "vrs_symbolic.campaign.replay:replay_trial", "trial", shares_default=False),
    ),
    "campaign": (
        _link("--trials", _CAMPAIGN_SPEC, "trials", shares_default=False),
        _link("--vary", _CAMPAIGN_SPEC, "vary"),
        _link("--gains", _CAMPAIGN_SPEC, "gains"),
        _link("--seed", _CAMPAIGN_SPEC, "seed"),
        _link("--duration", _CAMPAIGN_SPEC, "duration_s"),
        _link("--threshold", _CAMPAIGN_SPEC, "threshold_m"),
        _link("--chunk-size", _CAMPAIGN_SPEC, "chunk_size"),
        _link("--links", _CAMPAIGN_SPEC, "links"),
        _link("--plant-rate", _CAMPAIGN_SPEC, "plant_rate_hz"),
        _link("--law", _CAMPAIGN_SPEC, "law"),
        _link("--out", _RUN_CAMPAIGN, "out_dir", shares_default=False),
        _link("--workers", _RUN_CAMPAIGN, "workers"),
        _link("--dask", _RUN_CAMPAIGN, "dask"),
        _link("--resume", _RUN_CAMPAIGN, "resume"),
        _link("--force", _RUN_CAMPAIGN, "force"),
        _link("--no-plots", _RUN_CAMPAIGN, "plots", negated=True),
        _link("--no-progress", _RUN_CAMPAIGN, "progress", negated=True),
    ),
    "reproduce": (
        _link("--out", _REPRODUCE, "out_dir"),
        _link("--scenario", _REPRODUCE, "scenarios"),
        _link("--no-plots", _REPRODUCE, "plots", negated=True),
        _link("--workers", _REPRODUCE, "workers"),
        _link("--no-cache", _REPRODUCE, "cache", negated=True),
    ),
    "derive": (
        _link("--out", "vrs_symbolic.derive:write_derivations", "out_dir"),
        _link("--samples", _DERIVATION_ITEMS, "n_samples"),
        _link("--seed", _DERIVATION_ITEMS, "seed"),
    ),
    # verify's options read their defaults from the library themselves; these entries check
    # them (the drift test) and name its options in errors.
    "verify": (
        _link("--rate", _VERIFY, "rate_hz"),
        _link("--vr-min", _REGION, "vr_min"),
        _link("--omega-max", _REGION, "omega_r_max"),
        _link("--e-max", _REGION, "e_xy_max"),
        _link("--samples", _VERIFY, "n_samples"),
        _link("--starts", _VERIFY, "n_starts"),
        _link("--seed", _VERIFY, "seed"),
        _link("--substeps", _VERIFY, "substeps"),
        _link("--mapping", _VERIFY, "mapping"),
    ),
    "codegen": (
        _link("--out", "vrs_symbolic.codegen.bundle:generate_bundle", "out_dir", shares_default=False),
        _link("--precision", _BUNDLE_CONFIG, "precision"),
        _link("--prefix", _BUNDLE_CONFIG, "prefix"),
        _link("--resolution", _EXPORT_OPTIONS, "resolution"),
        _link("--mapping", _EXPORT_OPTIONS, "mapping"),
        _link("--lookahead", _EXPORT_OPTIONS, "lookahead"),
        _link("--reading", _EXPORT_OPTIONS, "reading"),
        _link("--samples", _RUN_CHECK, "samples"),
        _link("--seed", _RUN_CHECK, "seed"),
        _link("--no-cross", _RUN_CHECK, "cross", negated=True),
    ),
    "tune": (
        _link("--scenario", _PREPARE, "scenarios", shares_default=False),
        _link("--params", _PREPARE, "params"),
        _link("--gains", _PREPARE, "gains"),
        _link("--method", _RUN_TUNING, "method"),
        _link("--bounds", _PREPARE, "bounds"),
        _link("--seeds", _PREPARE, "seeds"),
        _link("--aggregate", _SPEC, "aggregate"),
        _link("--normalize", _SPEC, "normalize"),
        _link("--loss", _SPEC, "loss"),
        _link("--error-cap", _SPEC, "error_cap_m"),
        _link("--w-effort", _SPEC, "w_effort"),
        _link("--w-rate", _SPEC, "w_rate"),
        _link("--settle", _SPEC, "settle_s"),
        _link("--horizon", _SPEC, "horizon_s"),
        _link("--substeps", _SPEC, "substeps"),
        _link("--sign-width", _SPEC, "sign_width"),
        _link("--sensitivity-window", _SPEC, "sensitivity_window_s"),
        _link("--barrier", _RUN_TUNING, "barrier"),
        _link("--speed-quantile", _PREPARE, "speed_quantile"),
        _link("--speed-margin", _PREPARE, "speed_margin"),
        _link("--omega-r-max", _PREPARE, "omega_r_max"),
        _link("--max-iter", _RUN_TUNING, "max_iter"),
        _link("--time-limit", _RUN_TUNING, "time_limit_s"),
        _link("--starts", _RUN_TUNING, "n_starts"),
        _link("--start-radius", _RUN_TUNING, "start_radius"),
        _link("--workers", _RUN_TUNING, "workers"),
        _link("--dask", _RUN_TUNING, "dask"),
        _link("--cma-sigma", _RUN_TUNING, "sigma0"),
        _link("--popsize", _RUN_TUNING, "popsize"),
        _link("--seed", _RUN_TUNING, "seed"),
        _link("--backend", _PREPARE, "backend"),
        _link("--no-progress", _RUN_TUNING, "progress", negated=True),
        _link("--w-link-force", "vrs_symbolic.tune.admittance:AdmittanceCost", "link_force_weight_m"),
        _link("--vary", _ROBUST, "vary"),
        _link("--trials", _ROBUST, "trials"),
        _link("--trial-seed", _ROBUST, "campaign_seed"),
        _link("--quantile", _ROBUST, "quantile"),
        _link("--robust-objective", _ROBUST, "objective"),
        _link("--threshold", _ROBUST, "threshold_m"),
    ),
    "landscape": (
        _link("--scenario", _LANDSCAPE, "scenario", shares_default=False),
        _link("--params", _LANDSCAPE, "params"),
        _link("--gains", _LANDSCAPE, "gains"),
        _link("--points", _LANDSCAPE, "points"),
        _link("--span", _LANDSCAPE, "span"),
        _link("--bounds", _LANDSCAPE, "bounds"),
        _link("--refine-evals", _LANDSCAPE, "refine_evals"),
        _link("--refine-starts", _LANDSCAPE, "refine_starts"),
        _link("--scan-points", _LANDSCAPE, "scan_points"),
        _link("--scan-step", _LANDSCAPE, "scan_step"),
        _link("--metric", _LANDSCAPE, "metric"),
        _link("--target", "vrs_symbolic.tune.landscape:landscape_markdown", "target"),
        _link("--workers", _LANDSCAPE, "workers"),
        _link("--dask", _LANDSCAPE, "dask"),
        _link("--seed", _LANDSCAPE, "seed"),
        _link("--no-progress", _LANDSCAPE, "progress", negated=True),
    ),
}


def _resolve(target: str) -> Any:
    module_name, _, qualname = target.partition(":")
    obj: Any = importlib.import_module(module_name)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def library_default(entry: LibraryArgument) -> Any:
    """The default of ``entry.argument`` as the library declares it.

    Raises
    ------
    ValueError
        The target has no such argument, or the argument has no plain default (a required
        parameter, a ``default_factory`` field).
    """
    target = _resolve(entry.target)
    if dataclasses.is_dataclass(target):
        fields = {f.name: f for f in dataclasses.fields(target)}
        if entry.argument not in fields:
            raise ValueError(f"argument: expected a field of {entry.target}, got {entry.argument!r}")
        default = fields[entry.argument].default
        if default is dataclasses.MISSING:
            raise ValueError(f"argument: expected a field with a plain default, got {entry.target}.{entry.argument}")
        return default
    parameters = inspect.signature(target).parameters
    if entry.argument not in parameters:
        raise ValueError(f"argument: expected a parameter of {entry.target}, got {entry.argument!r}")
    default = parameters[entry.argument].default
    if default is inspect.Parameter.empty:
        raise ValueError(f"argument: expected a parameter with a default, got {entry.target}({entry.argument})")
    return default


def defaults_for(command: str) -> dict[str, Any]:
    """``{flag: library default}`` for the options of ``command`` that share the library's default.

    ``--no-...`` switches are left out: their default is argparse's False (the table records
    which library True they stand for).
    """
    if command not in OPTIONS:
        raise ValueError(f"command: expected one of {sorted(OPTIONS)}, got {command!r}")
    return {e.flag: library_default(e) for e in OPTIONS[command] if e.shares_default and not e.negated}


def argument_flags(command: str) -> dict[str, str]:
    """``{library argument: flag}`` for ``command`` (empty for a command not in the table)."""
    return {e.argument: e.flag for e in OPTIONS.get(command, ())}


def add_executor_arguments(parser, default: dict[str, Any], *, runs: str, workers_default: str) -> None:
    """``--workers K`` and ``--dask local|tcp://HOST:PORT``, the executor options that ``campaign``,
    ``tune`` and ``landscape`` share (``runs``: what the executor runs, ``workers_default``: the
    default said in words), with the command's library defaults ``default``."""
    parser.add_argument("--workers", type=int, default=default["--workers"], metavar="K",
                        help=f"worker processes for {runs} (default {workers_default})")
    parser.add_argument("--dask", default=default["--dask"], metavar="local|tcp://HOST:PORT",
                        help=f"run {runs} on dask.distributed: a LocalCluster of --workers on 127.0.0.1, or a "
                             "scheduler's address")
