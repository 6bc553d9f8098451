"""The ``vrs verify`` command (CLI layer): options (:func:`add_arguments`) and what it runs (:func:`run`).

Every default is the library's (the signature of :func:`~vrs_symbolic.verify.checks.verify`,
:class:`~vrs_symbolic.verify.inputs.OperatingRegion`, :data:`~vrs_symbolic.verify.inputs.LAWS`),
never typed again here. Bad option values are refused with the option's name before the
library is called, so messages name ``--rate``, not the Python argument ``rate_hz``.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math

import numpy as np
from pathlib import Path

from vrs_symbolic.cli.outputs import output_file, output_target
from vrs_symbolic.limits import check_count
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

#: the map's name in the ``--out`` folder of ``vrs verify --map`` (default: the working folder)
MAP_NAME = "stability_map.png"
_VERIFY_DEFAULTS = {name: p.default for name, p in inspect.signature(verify).parameters.items()}
_REGION_DEFAULTS = OperatingRegion()


class _Given(argparse.Action):
    """Store the value and remember that the option was given (``--scenario`` fills the others)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given_options = set(getattr(namespace, "given_options", None) or ()) | {self.dest}


def _given(args, dest: str) -> bool:
    return dest in (getattr(args, "given_options", None) or ())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``vrs verify`` to ``parser``."""
    parser.add_argument("--gains", default=DEFAULT_GAINS, metavar="FILE",
                        help="gain file or name (default: %(default)s)")
    parser.add_argument("--rate", type=float, action=_Given, default=_VERIFY_DEFAULTS["rate_hz"], metavar="HZ",
                        help="control rate in Hz (default %(default)g)")
    parser.add_argument("--vr-max", type=float, action=_Given, default=None, metavar="V",
                        help="largest module reference speed of the region, m/s (default: the gain set's v_max)")
    parser.add_argument("--vr-min", type=float, default=_REGION_DEFAULTS.vr_min, metavar="V",
                        help="smallest reference speed, m/s (default %(default)g)")
    parser.add_argument("--omega-max", type=float, action=_Given, default=_REGION_DEFAULTS.omega_r_max, metavar="W",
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
    parser.add_argument("--map", action="store_true",
                        help="draw the stability map (control rate vs reference speed, spectral radius as colour, "
                             "the analytic boundary, simulated runs of --map-scenario) instead of the checks")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help=f"with --map: the folder of {MAP_NAME} (default: the working folder); an old-style "
                             "--out FILE.png still works, with a deprecation warning")
    parser.add_argument("--file", default=None, metavar="FILE.png",
                        help="with --map: the PNG to write instead of DIR/" + MAP_NAME)
    parser.add_argument("--map-scenario", default="fig9", metavar="NAME",
                        help="with --map: scenario simulated at 5, 10, 20 and 50 Hz for the overlay "
                             "(default %(default)s; 'none' for no runs)")
    parser.add_argument("--schedule", default=None, metavar="SLOTS.toml",
                        help="check the module references along a slot schedule of vrs plan at --rate (spectral "
                             "radius of the one-period map < 1, speed below the analytic bound), then stop")
    parser.add_argument("--derive-schedule", action="store_true",
                        help="derive schedule_vT of the speed schedule from the one-period map for --rho-max over the "
                             "region's speeds and |omega_r|, print it (and write it with --write-gains), then stop")
    parser.add_argument("--rho-max", type=float, default=None, metavar="RHO",
                        help="spectral radius bound of --derive-schedule (default: the gain set's rate_aware.rho_max)")
    parser.add_argument("--inner-loop", default="asmc_lag", choices=["ideal", "asmc_lag"],
                        help="inner-loop model of --derive-schedule's map (default %(default)s)")
    parser.add_argument("--write-gains", default=None, metavar="FILE",
                        help="with --derive-schedule: write the gain set with the derived schedule_vT to FILE")
    parser.add_argument("--uncertainty", default=None, metavar="SPEC|FILE.toml",
                        help="instead of the checks: the worst acceleration mismatch per channel over the set "
                             "(the syntax of vrs campaign --vary: mass=0.3,inertia=0.3,resistance=0.4, factors on the "
                             "gain set's [plant] scales) against gamma and the condition at --rate; exit 1 when a "
                             "channel runs out; --samples points and --starts ipopt starts per channel and sign")
    parser.add_argument("--scenario", default=None, metavar="NAME",
                        help="verify for a scenario (or held-out case) as it runs: apply its overrides to the gain "
                             "set, check at its control rate (unless --rate) over the region its run visits: module "
                             "reference speeds up to their peak (unless --vr-max), |omega_r| up to its peak capped at "
                             "--omega-max; with --uncertainty its [ground] stick-slip factor (1 +- amplitude) also "
                             "multiplies the resistance")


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


def _check_slot_schedule(args, gs, rate: float) -> int:
    """``--schedule``: module reference speeds and turn rates along a slot schedule at the control rate."""
    import json

    from vrs_symbolic.schedule import load_schedule
    from vrs_symbolic.verify.slot_schedule import check_schedule

    from vrs_symbolic.params import ParamError

    try:
        schedule = load_schedule(args.schedule)
    except (ParamError, OSError) as exc:  # the reader's words, under the option that named the file
        raise ParamError(f"--schedule: {exc}") from None
    res = check_schedule(schedule, gs, rate, substeps=args.substeps)
    if res["points"]:
        print(f"slot schedule {args.schedule} at {rate:g} Hz: {res['points']} module references, v_r <= "
              f"{res['v_r_max_mps']:.3f} m/s (bound {res['vr_bound_mps']:.3f}), |omega_r| <= {res['omega_r_max_radps']:.3f} "
              f"rad/s, spectral radius <= {res['rho_max']:.4f} (at s = {res['s_m']:.2f} m, {res['module']}): "
              f"{'OK' if res['ok'] else 'VIOLATION'}")
    else:
        print(f"slot schedule {args.schedule}: no window (the fixed formation)")
    if args.json:
        atomic_write_text(args.json, json.dumps(res, indent=2) + "\n")
    return 0 if res["ok"] else 1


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
    scenario = None
    if args.uncertainty is not None and (args.map or args.derive_schedule):
        raise ValueError(f"--uncertainty: not with {'--map' if args.map else '--derive-schedule'} (one mode at a time)")
    if args.uncertainty is not None and args.mapping != "model":
        raise ValueError(f"--mapping: --uncertainty holds for the 'model' mapping of eq (26) (sdot = D (d - gamma "
                         f"sat(s, eps))), got {args.mapping!r}")
    vr_max = gs.pursuit.v_max if args.vr_max is None else _positive_finite("--vr-max", args.vr_max)
    if args.scenario is not None:
        if args.map or args.derive_schedule:
            raise ValueError(f"--scenario: not with {'--map' if args.map else '--derive-schedule'} (they take the "
                             "region from --vr-max and --omega-max)")
        from vrs_symbolic.tune.evaluate import reference_region, resolve_case

        try:
            case = resolve_case(args.scenario)
        except ValueError as exc:  # the resolver's words, under the option
            raise ValueError(f"--scenario: {exc}") from None
        scenario = case.load()[0]
        # the region the scenario's run visits, at its control rate (explicit options win)
        seen = reference_region(case, gs, omega_r_max=_positive_finite("--omega-max", args.omega_max))
        gs = gs.with_overrides(scenario.overrides)  # as the scenario (and a campaign) runs it
        if not _given(args, "rate"):
            rate = seen.rate_hz
        if not _given(args, "vr_max"):
            vr_max = seen.vr_max_mps
        args.omega_max = max(seen.omega_r_max_radps, 1e-3)
        print(f"vrs verify --scenario {args.scenario}: {rate:g} Hz, module reference speeds up to {vr_max:.4g} m/s, "
              f"|omega_r| up to {args.omega_max:.4g} rad/s (peak {seen.omega_r_peak_radps:.4g}, capped at "
              f"{seen.omega_r_cap_radps:g})")
    check_count("--samples", args.samples, "verify.n_samples")
    check_count("--starts", args.starts, "verify.n_starts")
    check_count("--substeps", args.substeps, "verify.substeps")
    region = _region_from(args, vr_max)
    if args.scenario is not None and not _given(args, "vr_max"):
        region = dataclasses.replace(region, speeds_from=args.scenario)  # the speeds its run reaches
    if args.write_gains is not None and not args.derive_schedule:
        raise ValueError("--write-gains: applies to --derive-schedule only (it would write nothing); add "
                         "--derive-schedule")
    # every output checked before the work starts (a fifo, device or folder is refused by name)
    if args.json:
        output_file(args.json, "--json")
    if args.figure and not args.no_figure:
        output_file(args.figure, "--figure")
    elif args.json and not args.no_figure and not (args.map or args.derive_schedule):  # the figure next to --json
        output_file(Path(args.json).with_suffix(".png"), "--figure (default: next to --json)")
    if args.derive_schedule and args.write_gains is not None:
        output_file(args.write_gains, "--write-gains")
    if (args.out is not None or args.file is not None) and not args.map:
        raise ValueError(f"{'--out' if args.out is not None else '--file'}: applies to --map only (the checks write "
                         "--json and --figure); add --map")
    if args.map and not args.derive_schedule:
        args.map_file = str(output_target(args.out, args.file, name=MAP_NAME, suffix=".png", default_folder=".",
                                          command="verify --map"))
    if args.schedule is not None:  # issue 21
        return _check_slot_schedule(args, gs, rate)
    if args.derive_schedule:
        return _derive_schedule(args, gs, rate, region)
    if args.map:
        return _stability_map(args, gs, region)
    if args.uncertainty is not None:
        return _uncertainty(args, gs, rate, region, scenario)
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


def _derive_schedule(args, gs, rate: float, region: OperatingRegion) -> int:
    """``vrs verify --derive-schedule``: print (and write) the derived schedule; 1 when rho_max is out of reach."""
    import dataclasses

    from vrs_symbolic.params import save_gains
    from vrs_symbolic.verify.schedule import derive_schedule

    rho = gs.rate_aware.rho_max if args.rho_max is None else args.rho_max
    if not (math.isfinite(rho) and 0 < rho < 1):
        raise ValueError(f"--rho-max: expected a number in (0, 1), got {args.rho_max!r}")
    d = derive_schedule(gs.module, rate, rho_max=rho, vr_max=region.vr_max, omega_r_max=region.omega_r_max,
                        rate_aware=gs.rate_aware, options=gs.rate_aware_options, inner_loop=args.inner_loop,
                        substeps=args.substeps)
    print(f"vrs verify --derive-schedule: K_y {gs.module.K_y:g}, K_th {gs.module.K_th:g}, rate {rate:g} Hz, rho_max {rho:g}, "
          f"v_r up to {region.vr_max:g} m/s, |omega_r| <= {region.omega_r_max:g} rad/s, {args.inner_loop} inner loop")
    print(f"  method: {d['method']}")
    print(f"  closed form (straight, ideal tracking): schedule_vT = {d['closed_form_ideal_straight']}")
    if d["schedule_vT"] is None:
        print(f"  no schedule_vT reaches rho_max {rho:g} (smallest worst-case spectral radius {d['rho_at_schedule']:.6g})")
        return 1
    print(f"  schedule_vT = {d['schedule_vT']:g} m (full gains below v_r = {d['schedule_speed_mps']:.4g} m/s); worst "
          f"spectral radius there {d['rho_at_schedule']:.6g}")
    if args.write_gains:
        ra = gs.rate_aware.replace(rho_max=rho, schedule_vT=d["schedule_vT"])
        prov = dict(gs.provenance)
        prov["schedule"] = (f"schedule_vT derived by vrs verify --derive-schedule --rate {rate:g} --vr-max {region.vr_max:g} "
                            f"--omega-max {region.omega_r_max:g} --rho-max {rho:g} --inner-loop {args.inner_loop}")
        save_gains(dataclasses.replace(gs, rate_aware=ra, provenance=prov), args.write_gains)
        print(f"  wrote {args.write_gains}")
    return 0


def _uncertainty(args, gs, rate: float, region: OperatingRegion, scenario) -> int:
    """``vrs verify --uncertainty SPEC``: the mismatch table; 0 when both channels cover the set, else 1."""
    from vrs_symbolic.cli.campaign import read_vary
    from vrs_symbolic.verify.uncertainty import uncertainty_check

    if not args.uncertainty.strip():  # nothing to vary would check the nominal plant and say so as a verdict
        raise ValueError("--uncertainty: expected NAME=SPREAD[,NAME=SPREAD...] (e.g. mass=0.3,inertia=0.3,"
                         "resistance=0.4) or a .toml file, got ''")
    try:
        result = uncertainty_check(gs, read_vary(args.uncertainty), region=region, rate_hz=rate, scenario=scenario,
                                   n_samples=args.samples, n_starts=args.starts, seed=args.seed)
    except (ValueError, OSError) as exc:  # the campaign parser's words ("vary: ..."), under this option
        reason = str(exc)
        if not reason.startswith("vary: "):
            raise
        raise ValueError(f"--uncertainty: {reason[len('vary: '):]}") from None
    print(result.summary())
    if args.json:
        atomic_write_text(args.json, result.to_json())
        print(f"  wrote {args.json}")
    return 0 if result.ok else 1


def _stability_map(args, gs, region: OperatingRegion) -> int:
    """``vrs verify --map``: write the stability map; 0 when written."""
    from vrs_symbolic.verify.figure import write_stability_map
    from vrs_symbolic.verify.stability_map import simulated_runs, stability_map

    data = stability_map(gs, vr_max=max(region.vr_max, 15.0), omega_r_max=region.omega_r_max)
    runs = None if args.map_scenario in ("none", "") else simulated_runs(args.map_scenario, gs)
    write_stability_map(data, args.map_file, runs)
    for name, by_loop in data["laws"].items():
        for il, rho in by_loop.items():
            i10 = int(np.argmin(np.abs(data["rates_hz"] - 10.0)))
            unstable = data["vr_mps"][rho[i10] >= 1]
            first = f"from v_r = {unstable.min():.3g} m/s" if unstable.size else "nowhere"
            print(f"  {name} law, {il} inner loop: at {data['rates_hz'][i10]:.3g} Hz unstable {first} "
                  f"(grid of {data['vr_mps'].size} speeds to {data['vr_mps'][-1]:g} m/s)")
    for run in runs or []:
        print(f"  {args.map_scenario}, {run['law']} law, at {run['rate_hz']:g} Hz: largest module v_r {run['vr_max_mps']:.3g} m/s, "
              f"{'diverged' if run['diverged'] else 'not diverged'}")
    print(f"  wrote {args.map_file}")
    return 0
