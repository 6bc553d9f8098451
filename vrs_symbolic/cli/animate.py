"""``vrs animate``: an animated GIF of a run folder written by ``vrs simulate``."""

from __future__ import annotations

import argparse
import time

from vrs_symbolic.cli.defaults import defaults_for

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``vrs animate`` to ``parser``."""
    default = defaults_for("animate")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder written by vrs simulate --out (trajectory.csv)")
    parser.add_argument("--out", metavar="FILE.gif", default=default["--out"],
                        help="the GIF (default RUN_DIR/animation.gif)")
    parser.add_argument("--frames", type=int, metavar="N", default=default["--frames"],
                        help=f"most frames, evenly spaced over the run (default {default['--frames']})")
    parser.add_argument("--fps", type=float, default=default["--fps"],
                        help=f"frames per second (default {default['--fps']:g})")
    parser.add_argument("--dpi", type=float, default=default["--dpi"],
                        help=f"resolution of the frames (default {default['--dpi']:g}; the figure is 10 x 4.6 in)")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs animate``: write the GIF, print its size and the time it took."""
    from pathlib import Path

    from vrs_symbolic.animate import animate_run
    from vrs_symbolic.cli.outputs import output_file

    # before the drawing: a fifo, device or folder at --out is refused by name
    output_file(args.out if args.out is not None else Path(args.run_dir) / "animation.gif", "--out", suffix=".gif")
    t0 = time.perf_counter()
    gif = animate_run(args.run_dir, args.out, max_frames=args.frames, fps=args.fps, dpi=args.dpi)
    print(f"{gif}: {gif.stat().st_size / 1e6:.2f} MB in {time.perf_counter() - t0:.1f} s")
    return 0
