"""The ``vrs verify`` command (CLI layer): options (:func:`add_arguments`) and what it runs (:func:`run`).

Every default is the library's (the signature of :func:`~vrs_symbolic.verify.checks.verify`,
:class:`~vrs_symbolic.verify.inputs.OperatingRegion`, :data:`~vrs_symbolic.verify.inputs.LAWS`),
never typed again here. Bad option values are refused with the option's name before the
library is called, so messages name ``--rate``, not the Python argument ``rate_hz``.
"""

from __future__ import annotations

import argparse
import inspect
import math
from pathlib import Path

from vrs_symbolic.cli.outputs import output_file
from vrs_symbolic.params import atomic_write_text
from vrs_symbolic.symbolic.smc import MAPPINGS
from vrs_symbolic.verify.checks import verify
from vrs_symbolic.verify.inputs import (
    DEFAULT_GAINS,
    DEFAULT_LAW,
    LAWS,
    OperatingRegion,
    _positive_finite,
    resolve_gains,
)

__all__ = ["add_arguments", "run"]

_VERIFY_DEFAULTS = {name: p.default for name, p in inspect.signature(verify).parameters.items()}
_REGION_DEFAULTS = OperatingRegion()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``vrs verify`` to ``parser``."""
    parser.add_argument("--gains", default=DEFAULT_GAINS, metavar="FILE",
                        help="gain file or name (default: %(default)s)")
    parser.add_argument("--rate", type=float, default=_VERIFY_DEFAULTS["rate_hz"], metavar="HZ",
                        help="control rate in Hz (default %(default)g)")
    parser.add_argument("--vr-max", type=float, default=None, metavar="V",
                        help="largest module reference speed of the region, m/s (default: the gain set's v_max)")
    parser.add_argument("--vr-min", type=float, default=_REGION_DEFAULTS.vr_min, metavar="V",
                        help="smallest reference speed, m/s (default %(default)g)")
    parser.add_argument("--omega-max", type=float, default=_REGION_DEFAULTS.omega_r_max, metavar="W",
                        help="largest |omega_r|, rad/s (default %(default)g)")
    parser.add_argument("--e-max", type=float, default=_REGION_DEFAULTS.e_xy_max, metavar="E",
                        help="largest |e_x|, |e_y|, m (default %(default)g)")
    parser.add_argument("--samples", type=int, default=_VERIFY_DEFAULTS["n_samples"], metavar="N",
                        help="continuous-time samples (default %(default)d)")
    parser.add_argument("--starts", type=int, default=_VERIFY_DEFAULTS["n_starts"], metavar="N",
                        help="random ipopt starts (default %(default)d)")
    parser.add_argument("--seed", type=int, default=_VERIFY_DEFAULTS["seed"],
                        help="sampling seed (default %(default)d)")
    parser.add_argument("--substeps", type=int, default=_VERIFY_DEFAULTS["substeps"],
                        help="RK4 substeps per control period (default %(default)d)")
    parser.add_argument("--law", default=DEFAULT_LAW, choices=sorted(LAWS),
                        help="kinematic law (default %(default)s: eq (21)); other laws are passed to "
                             "vrs_symbolic.verify.verify as callables")
    parser.add_argument("--mapping", default=_VERIFY_DEFAULTS["mapping"], choices=list(MAPPINGS),
                        help="switching-term mapping of eq (26) (default %(default)s)")
    parser.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    parser.add_argument("--figure", default=None, metavar="FILE",
                        help="write the region figure (PNG); default: next to --json, FILE.png")
    parser.add_argument("--no-figure", action="store_true", help="do not write the figure")


def _region_from(args, vr_max: float) -> OperatingRegion:
    """The operating region of the options, each bound checked under its option's name."""
    vr_min = float(args.vr_min)
    if not math.isfinite(vr_min) or vr_min > vr_max:
        raise ValueError(f"--vr-min: expected a finite number <= the region's largest speed {vr_max:g} m/s "
                         f"(--vr-max), got {args.vr_min!r}")
    try:
        return OperatingRegion(e_xy_max=_positive_finite("--e-max", args.e_max), vr_min=vr_min, vr_max=vr_max,
                               omega_r_max=_positive_finite("--omega-max", args.omega_max))
    except ValueError as exc:  # the region's own bounds, under the options that set them
        reason = str(exc)
        for field_name, flag in (("region.e_xy_max", "--e-max"), ("region.vr_max", "--vr-max"),
                                 ("region.omega_r_max", "--omega-max")):
            reason = reason.replace(field_name, flag)
        raise ValueError(reason) from None


def run(args: argparse.Namespace) -> int:
    """Run ``vrs verify``.

    Returns
    -------
    int
        0 when no violation is found, 1 otherwise.

    Raises
    ------
    ValueError
        A bad option value (named by its option) or gain file.
    """
    rate = _positive_finite("--rate", args.rate)
    gs = resolve_gains(args.gains)
    vr_max = gs.pursuit.v_max if args.vr_max is None else _positive_finite("--vr-max", args.vr_max)
    if args.samples < 1:
        raise ValueError(f"--samples: expected a positive integer, got {args.samples}")
    if args.starts < 0:
        raise ValueError(f"--starts: expected a non-negative integer, got {args.starts}")
    if args.substeps < 1:
        raise ValueError(f"--substeps: expected a positive integer, got {args.substeps}")
    region = _region_from(args, vr_max)
    if args.json:
        output_file(args.json, "--json")
    if args.figure and not args.no_figure:
        output_file(args.figure, "--figure")
    result = verify(gs, rate_hz=rate, region=region, law=args.law, mapping=args.mapping, n_samples=args.samples,
                    n_starts=args.starts, seed=args.seed, substeps=args.substeps)
    print(result.summary())
    if args.json:
        atomic_write_text(args.json, result.to_json())
        print(f"  wrote {args.json}")
    figure = args.figure or (str(Path(args.json).with_suffix(".png")) if args.json else None)
    if figure and not args.no_figure:
        from vrs_symbolic.verify.figure import write_region_figure  # matplotlib only when a figure is written

        write_region_figure(result, figure)
        print(f"  wrote {figure}")
    return 0 if result.ok else 1
