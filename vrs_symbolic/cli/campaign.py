"""``vrs campaign``: many trials of a scenario under drawn variations; trials.csv, summary.json, figures.

::

    vrs campaign fig10 --trials 1000 --out out/fig10-campaign --vary mass=0.3,inertia=0.3,resistance=0.4
    vrs campaign fig10 --trials 1000 --out out/fig10-campaign --resume          # after a Ctrl-C
    vrs campaign fig10 --trials 200 --out out/c --dask local --workers 2        # on a dask LocalCluster

The method is :func:`vrs_symbolic.campaign.runner.run_campaign`; this module maps the options
onto a :class:`~vrs_symbolic.campaign.trials.CampaignSpec` and its arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path as FsPath

from vrs_symbolic.cli.defaults import add_executor_arguments, defaults_for

__all__ = ["add_arguments", "run", "read_vary"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs campaign``."""
    default = defaults_for("campaign")
    parser.add_argument("scenario", help="scenario name or TOML file (with a formation)")
    parser.add_argument("--trials", type=int, required=True, metavar="N", help="number of trials")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder of trials.csv, summary.json, figures/")
    parser.add_argument("--vary", default=default["--vary"], metavar="SPEC|FILE.toml",
                        help="what varies: NAME=SPREAD[:relative|:absolute],... (mass, inertia, resistance, "
                             "offset_m, offset_rad, link_stiffness; linked starts are moved to rest length "
                             "unless the word stretched_starts is in the list), or a TOML file with a [vary] table "
                             f"(default {default['--vary']})")
    parser.add_argument("--gains", default=default["--gains"], metavar="FILE.toml",
                        help="gain set (name or TOML file); default: the scenario's")
    parser.add_argument("--seed", type=int, default=default["--seed"],
                        help=f"campaign seed: trial k depends on (seed, k) only (default {default['--seed']})")
    parser.add_argument("--duration", type=float, default=default["--duration"], metavar="S",
                        help="simulated time of each trial (default: the scenario's)")
    parser.add_argument("--plant-rate", type=float, default=default["--plant-rate"], metavar="HZ",
                        help="plant integration rate of every trial, a whole multiple of the control rate (default: "
                             "the scenario's; 1000 is the reference mode)")
    parser.add_argument("--law", choices=("vrs_asmc", "individual_pid", "nmpc"), default=default["--law"],
                        help="module controller of every trial instead of the scenario's (as vrs simulate --law)")
    parser.add_argument("--threshold", type=float, default=default["--threshold"], metavar="M",
                        help="bounded: max module error after 5 s below M metres, not diverged and no link broken "
                             f"(default {default['--threshold']:g})")
    parser.add_argument("--links", choices=("on", "off"), default=default["--links"],
                        help="simulate the formation's physical links (default: the scenario's); the trials of a "
                             "chunk run batched either way")
    parser.add_argument("--chunk-size", type=int, default=default["--chunk-size"], metavar="N",
                        help=f"trials per unit of work and checkpoint (default {default['--chunk-size']})")
    add_executor_arguments(parser, default, runs="the trials", workers_default="the CPUs; 1: in this process")
    parser.add_argument("--resume", action="store_true", help="keep the trials already in DIR and run the rest")
    parser.add_argument("--force", action="store_true",
                        help="replace the results of the campaign already in DIR (only the files it wrote)")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--no-progress", action="store_true")


def read_vary(value: str):
    """The ``--vary`` value: a TOML file's ``[vary]`` table (or the whole file), else the text itself."""
    if value.endswith(".toml"):
        from vrs_symbolic.params import read_toml

        if not FsPath(value).exists():
            raise FileNotFoundError(f"vary: no file {value!r}")
        data = read_toml(value, "vary")
        return data.get("vary", data)
    return value


def _interval(ci) -> str:
    return "[" + ", ".join("inf" if v is None else f"{v:.4g}" for v in ci) + "]"


def run(args: argparse.Namespace) -> int:
    """Run ``vrs campaign``; prints a one-line summary (exit 130 after Ctrl-C: resume with --resume)."""
    from vrs_symbolic.campaign.runner import CampaignInterrupted, run_campaign
    from vrs_symbolic.campaign.trials import CampaignSpec

    from vrs_symbolic.cli.outputs import output_folder

    if args.resume and args.force:
        raise ValueError("--force: replaces a campaign's results, --resume keeps them; pass one of them")
    from vrs_symbolic.campaign.runner import SPEC_FILE, SUMMARY_FILE, TRIALS_FILE

    # an empty name, a file, a fifo or a folder that cannot be written (the folder's owner: run_campaign)
    output_folder(args.out, "--out", files=(SPEC_FILE, TRIALS_FILE, SUMMARY_FILE))
    spec = CampaignSpec(scenario=args.scenario, trials=args.trials, vary=read_vary(args.vary), seed=args.seed,
                        gains=args.gains, duration_s=args.duration, threshold_m=args.threshold,
                        chunk_size=args.chunk_size, links={"on": True, "off": False, None: None}[args.links],
                        plant_rate_hz=args.plant_rate, law=args.law)
    try:
        res = run_campaign(spec, args.out, workers=args.workers, dask=args.dask, resume=args.resume,
                           plots=not args.no_plots, progress=not args.no_progress, force=args.force)
    except CampaignInterrupted as exc:
        print(f"vrs campaign: interrupted after {exc.completed} of {exc.trials} trials (saved in {args.out}); "
              "finish with --resume", file=sys.stderr)
        return 130
    s = res.summary
    bf = s["bounded_fraction"]
    q = s["mean_pos_err_after_5s_m"]
    quant = ", ".join(f"{k}={'inf' if q[k]['value'] is None else format(q[k]['value'], '.4g')} {_interval(q[k]['ci95'])}"
                      for k in ("p50", "p90", "p99"))
    rate = res.computed_trials / res.wall_time_s if res.wall_time_s > 0 else float("nan")
    print(f"{s['scenario']}: {s['completed']}/{s['trials']} trials, bounded {bf['value']:.4f} {_interval(bf['ci95'])} "
          f"(Wilson 95 %, max err after 5 s < {s['threshold_m']:g} m), {s['diverged']} diverged"
          + ("" if s.get("trials_with_broken_link") is None else f", {s['trials_with_broken_link']} broke a link")
          + "; mean err after 5 s "
          f"{quant} m; worst trial {s['worst_trial']['trial']}; {res.wall_time_s:.1f} s, {rate:.2f} trials/s -> {args.out}")
    return 0
