"""``vrs animate``: an animated GIF of a run folder written by ``vrs simulate``."""

from __future__ import annotations

import argparse
import time

from vrs_symbolic.cli.defaults import defaults_for

__all__ = ["add_arguments", "run", "GIF_NAME"]

#: the GIF's name in the ``--out`` folder (default: the run folder itself)
GIF_NAME = "animation.gif"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``vrs animate`` to ``parser``."""
    default = defaults_for("animate")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder written by vrs simulate --out (trajectory.csv)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help=f"folder of the GIF, written as DIR/{GIF_NAME} (default RUN_DIR: RUN_DIR/{GIF_NAME})")
    parser.add_argument("--file", metavar="FILE.gif", default=default["--file"],
                        help="write the GIF to this file instead (a .gif name)")
    parser.add_argument("--frames", type=int, metavar="N", default=default["--frames"],
                        help=f"most frames, evenly spaced over the run (default {default['--frames']})")
    parser.add_argument("--fps", type=float, default=default["--fps"],
                        help=f"frames per second (default {default['--fps']:g})")
    parser.add_argument("--dpi", type=float, default=default["--dpi"],
                        help=f"resolution of the frames (default {default['--dpi']:g}; the figure is 10 x 4.6 in)")


def run(args: argparse.Namespace) -> int:
    """Run ``vrs animate``: write the GIF, print its size and the time it took."""
    from vrs_symbolic.animate import animate_run
    from vrs_symbolic.cli.outputs import output_target

    # before the drawing: a fifo, device or folder where the GIF goes is refused by name
    target = output_target(args.out, args.file, name=GIF_NAME, suffix=".gif", default_folder=args.run_dir,
                           command="animate")
    t0 = time.perf_counter()
    gif = animate_run(args.run_dir, target, max_frames=args.frames, fps=args.fps, dpi=args.dpi)
    print(f"{gif}: {gif.stat().st_size / 1e6:.2f} MB in {time.perf_counter() - t0:.1f} s")
    return 0
