"""``vrs codegen``: write the C bundle for the module microcontrollers, optionally check it.

    vrs codegen --out DIR [--precision double|float] [--prefix PREFIX] [--check] [--schedule SLOTS.toml|SCENARIO] [--nmpc]

Exit status: 0 success, 1 the check failed, 2 bad input (one-line reason on stderr).
"""

from __future__ import annotations

import argparse

from vrs_symbolic.cli.defaults import defaults_for
from vrs_symbolic.cli.outputs import output_folder
from vrs_symbolic.params import GainSet, ParamError, atomic_write_text, load_gains
from vrs_symbolic.symbolic.pursuit import LOOKAHEAD_MODES, LOOKAHEAD_READINGS
from vrs_symbolic.symbolic.smc import RESOLUTIONS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vrs codegen``."""
    from vrs_symbolic.codegen.bundle import PRECISIONS
    from vrs_symbolic.codegen.functions import SHIPPABLE_MAPPINGS

    default = defaults_for("codegen")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="folder to write the bundle into (created if missing; other files in it are kept, and a file of a "
                             "bundle name that vrs codegen did not write, such as your own main.c, is refused)")
    parser.add_argument("--precision", choices=PRECISIONS, default=default["--precision"],
                        help="double: host profile; float: MCU profile with float math "
                             f"(default {default['--precision']})")
    parser.add_argument("--prefix", default=default["--prefix"],
                        help=f"prefix of every C symbol and file (default {default['--prefix']})")
    parser.add_argument("--check", action="store_true",
                        help="build on the host, prove parity with CasADi, inspect symbols, cross-compile "
                             "for Cortex-M4F and run the parity under qemu-arm where the toolchains exist")
    parser.add_argument("--gains", default=None, metavar="NAME|FILE",
                        help="gain set for the example main.c and the centre of the parity inputs (default paper)")
    parser.add_argument("--resolution", choices=RESOLUTIONS, default=default["--resolution"],
                        help="ASMC eq (25) resolution")
    parser.add_argument("--mapping", choices=SHIPPABLE_MAPPINGS, default=default["--mapping"],
                        help="ASMC eq (26) mapping")
    parser.add_argument("--lookahead", choices=LOOKAHEAD_MODES, default=default["--lookahead"],
                        help="look-ahead mode")
    parser.add_argument("--reading", choices=LOOKAHEAD_READINGS, default=default["--reading"], help="eq (5) reading")
    parser.add_argument("--samples", type=int, default=default["--samples"],
                        help=f"parity samples per function (default {default['--samples']})")
    parser.add_argument("--seed", type=int, default=default["--seed"], help="seed of the parity inputs")
    parser.add_argument("--no-cross", action="store_true", help="with --check: skip the ARM builds")
    parser.add_argument("--sanitize", action="store_true",
                        help="with --check: fuzz the wrapper under AddressSanitizer + UBSan (random in-range and "
                             "out-of-range inputs)")
    parser.add_argument("--schedule", metavar="SLOTS.toml|SCENARIO", default=None,
                        help="also write the C of a slot schedule's interpolation (issue 21: each module computes "
                             "its moving slot on board) into DIR/schedule/: a schedule file written by vrs plan, or a "
                             "scenario with a [formation_schedule] (its file, or planned as vrs plan plans it); with "
                             "--check its parity against the CasADi Function at --precision")
    parser.add_argument("--nmpc", action="store_true",
                        help="also write the C of the per-module NMPC step (issue 27: the OCP with casadi's sqpmethod and "
                             "qrqp inside, the gain set's [nmpc] structure) into DIR/nmpc/ at --precision, and print its "
                             "Cortex-M4F footprint where arm-none-eabi-gcc is installed")
    parser.add_argument("--fuzz-calls", type=int, default=None, metavar="N",
                        help="with --sanitize: fuzz iterations (default: the library's)")


def _gain_set(name: str | None) -> GainSet:
    """The named gain set; without a name the paper's, or its values as defaults when there is
    no ``gains/`` folder (an installed package)."""
    if name is None:
        try:
            return load_gains("paper")
        except ParamError:
            return GainSet()
    return load_gains(name)


def _schedule_step(schedule, c_dir, config):
    """The ``schedule-parity`` step of ``--check``: the schedule's C against its CasADi Function."""
    from vrs_symbolic.codegen.steps import CheckStep
    from vrs_symbolic.codegen.schedule_export import PARITY_TOLERANCES, schedule_parity

    tol = PARITY_TOLERANCES[config.precision]
    try:
        worst = schedule_parity(schedule, c_dir, prefix=config.prefix, precision=config.precision)
    except (OSError, RuntimeError) as exc:
        return CheckStep("schedule-parity", "FAIL", str(exc))
    ok = worst <= tol
    return CheckStep("schedule-parity", "ok" if ok else "FAIL",
                     f"slot interpolation ({len(schedule.windows)} window(s) x {len(schedule.names)} modules): max "
                     f"|C - CasADi| / max(1, |CasADi|) = {worst:.2e} {'<=' if ok else '>'} {tol:.0e} ({config.precision})",
                     {"max_error": worst, "tolerance": tol})


def run(args: argparse.Namespace) -> int:
    """Run ``vrs codegen``: 0 written (and checked), 1 the check failed."""
    from vrs_symbolic.codegen.bundle import BundleConfig, generate_bundle
    from vrs_symbolic.codegen.check import run_check
    from vrs_symbolic.codegen.functions import ExportOptions

    # checked before writing anything: --samples is only used by the check that follows
    if args.samples < 1:
        raise ValueError(f"--samples: expected a positive integer, got {args.samples}")
    if (args.sanitize or args.fuzz_calls is not None) and not args.check:
        raise ValueError("--sanitize and --fuzz-calls apply to --check only; add --check")
    if args.fuzz_calls is not None and args.fuzz_calls < 1:
        raise ValueError(f"--fuzz-calls: expected a positive integer, got {args.fuzz_calls}")
    schedule = None
    if args.schedule is not None:  # resolved (planned) before anything is written
        from vrs_symbolic.sim.scenario_plan import schedule_for

        schedule = schedule_for(args.schedule, where="--schedule")
    out = output_folder(args.out)
    gains = _gain_set(args.gains)
    # the gain set's [rate_aware] switches are part of the exported law
    options = ExportOptions.for_gain_set(gains, resolution=args.resolution, mapping=args.mapping,
                                         lookahead=args.lookahead, reading=args.reading)
    config = BundleConfig(precision=args.precision, prefix=args.prefix, options=options, gains=gains)
    bundle = generate_bundle(out, config)
    print(f"vrs codegen: wrote {len(bundle.files)} files to {out} ({config.precision}, prefix {config.prefix}; "
          f"bundle graph sha256 {bundle.provenance['bundle_graph_sha256'][:16]})")
    if schedule is not None:
        from vrs_symbolic.codegen.schedule_export import export_schedule_c

        files = export_schedule_c(schedule, out / "schedule", prefix=config.prefix, precision=config.precision)
        print(f"vrs codegen: wrote {len(files)} schedule files to {out / 'schedule'} ({len(schedule.windows)} window(s), "
              f"{len(schedule.names)} modules)")
    if args.nmpc:
        from vrs_symbolic.codegen.nmpc_export import export_nmpc_c, m4_footprint

        c_file, _ = export_nmpc_c(gains.nmpc_options, out / "nmpc", prefix=config.prefix, precision=config.precision)
        sizes = m4_footprint(c_file)
        o = gains.nmpc_options
        print(f"vrs codegen: wrote the NMPC step (N = {o.horizon}, {o.solver}, at most {o.max_iter} iterations) to "
              f"{c_file.parent}" + ("" if sizes is None else f"; Cortex-M4F .text {sizes['text']} B, .data {sizes['data']} B, "
                                                             f".bss {sizes['bss']} B"))
    if not args.check:
        return 0
    report = run_check(bundle, samples=args.samples, seed=args.seed, cross=not args.no_cross, sanitize=args.sanitize,
                       fuzz_calls=args.fuzz_calls)
    if schedule is not None:
        report.add(_schedule_step(schedule, out / "schedule", config))
    for line in report.lines():
        print(line)
    atomic_write_text(out / "check_report.json", report.to_json())
    _write_measurements(out / "README.md", report)
    return 0 if report.passed else 1


def _write_measurements(readme, report) -> None:
    """README.md gets the table of what the check measured (host ns per call, the M4F image), in place
    of an older one; the rest of the file is kept."""
    from vrs_symbolic.codegen.timing import measurements_markdown

    heading = "## Measured by `vrs codegen --check`"
    text = readme.read_text(encoding="utf-8") if readme.exists() else ""
    if heading in text:
        text = text[:text.index(heading)].rstrip("\n") + "\n"
    atomic_write_text(readme, text.rstrip("\n") + "\n\n" + measurements_markdown(report.as_dict()))
