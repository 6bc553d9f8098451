"""Draw the figure of each tutorial by running the tutorial's own commands (short durations).

Run from the checkout's root: ``python docs/_static/make_tutorial_figures.py [NAME ...]``
(default: every tutorial). Each figure is a file the toolkit itself writes (``vrs simulate
--out``, ``vrs verify --json``, ``vrs campaign --out``, ``vrs reproduce``'s figures step),
copied to ``docs/_static/tutorials/NAME.png`` and reduced to a palette PNG below 150 KB. The
commands run in a scratch folder; :data:`COMMANDS` lists them, and the tutorials' captions
say the same. The PNGs are committed: the docs build does not run this.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "_static" / "tutorials"
MAX_BYTES = 150_000

#: tutorial -> the commands its figure comes from (run in a scratch folder; the captions quote them)
COMMANDS = {
    "formation": ["vrs simulate fig10 --formation diamond4.toml --duration 30 --out runs/diamond4"],
    "path": ["vrs simulate fig6 --path oval.csv --closed --out runs/oval"],
    "stability": ["vrs verify --gains paper --rate 10 --samples 100000 --starts 4 --json verify.json"],
    "tuning": ["python examples/tune_for_my_formation.py tune (its 8 iterations)",
               "vrs simulate fig10 --formation tune/line3.toml --gains tune/tuned-line3.toml --duration 30 "
               "--out runs/tuned"],
    "robustness": ["vrs campaign fig10 --trials 40 --duration 12 --seed 1 --out campaigns/fig10"],
    "codegen": ["vrs simulate fig10 --controller c --duration 20 --out runs/fig10-c"],
    "report": ["vrs reproduce's figures step (report.run.run_scenarios) for fig9: reports/figures/fig9_modules.png"],
}


def _vrs(*argv: str) -> None:
    from vrs_symbolic.cli import main

    code = main(list(argv))
    if code != 0:
        raise SystemExit(f"vrs {' '.join(argv)}: exit {code}")


def _example_formation(script: str, name: str, folder: Path) -> Path:
    """The formation file an example script writes (its TOML text, as the tutorial shows it)."""
    text = (ROOT / "examples" / script).read_text()
    start = text.index("write_text('''\\\n") + len("write_text('''\\\n")
    path = folder / f"{name}.toml"
    path.write_text(text[start:text.index("''')", start)])
    return path


def _oval(folder: Path) -> Path:
    """The oval track of ``examples/own_path.py`` (racetrack-database CSV format)."""
    import numpy as np

    s = np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False)
    x = 60.0 * np.sign(np.cos(s)) * np.abs(np.cos(s)) ** 0.4
    y = 25.0 * np.sign(np.sin(s)) * np.abs(np.sin(s)) ** 0.4
    rows = "\n".join(f"{xi:.4f},{yi:.4f},5.0,5.0" for xi, yi in zip(x, y, strict=True))
    path = folder / "oval.csv"
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows + "\n")
    return path


def _one(folder: Path, pattern: str) -> Path:
    found = sorted(folder.glob(pattern))
    if len(found) != 1:
        raise SystemExit(f"expected one {pattern} in {folder}, found {[p.name for p in found]}")
    return found[0]


def figure(name: str, scratch: Path) -> Path:
    """Run the commands of tutorial ``name`` in ``scratch``; the PNG the toolkit wrote."""
    if name == "formation":
        _example_formation("own_formation.py", "diamond4", scratch)
        _vrs("simulate", "fig10", "--formation", "diamond4.toml", "--duration", "30", "--out", "runs/diamond4")
        return _one(scratch / "runs" / "diamond4", "*_modules.png")
    if name == "path":
        _oval(scratch)
        _vrs("simulate", "fig6", "--path", "oval.csv", "--closed", "--out", "runs/oval")
        return _one(scratch / "runs" / "oval", "*_vrs.png")
    if name == "stability":
        from vrs_symbolic.cli import main  # exit 1 at 10 Hz, as the tutorial says

        # the checkout's paper.toml by path: the figure's title then reads gains/paper.toml on any machine
        paper = ROOT / "gains" / "paper.toml"
        gains = str(paper) if paper.is_file() else "paper"
        code = main(["verify", "--gains", gains, "--rate", "10", "--samples", "100000", "--starts", "4",
                     "--json", "verify.json"])
        if code != 1:
            raise SystemExit(f"vrs verify --gains paper --rate 10: exit {code}, the tutorial says 1")
        return scratch / "verify.png"
    if name == "tuning":
        import runpy

        argv = sys.argv
        try:
            sys.argv = ["tune_for_my_formation.py", "tune"]
            runpy.run_path(str(ROOT / "examples" / "tune_for_my_formation.py"), run_name="__main__")
        finally:
            sys.argv = argv
        _vrs("simulate", "fig10", "--formation", "tune/line3.toml", "--gains", "tune/tuned-line3.toml",
             "--duration", "30", "--out", "runs/tuned")
        return _one(scratch / "runs" / "tuned", "*_modules.png")
    if name == "robustness":
        _vrs("campaign", "fig10", "--trials", "40", "--duration", "12", "--seed", "1", "--out", "campaigns/fig10")
        return scratch / "campaigns" / "fig10" / "figures" / "ecdf_error.png"
    if name == "codegen":
        _vrs("simulate", "fig10", "--controller", "c", "--duration", "20", "--out", "runs/fig10-c")
        return _one(scratch / "runs" / "fig10-c", "*_modules.png")
    if name == "report":
        from vrs_symbolic.report.run import run_scenarios

        run_scenarios(["fig9"], scratch / "reports")
        return scratch / "reports" / "figures" / "fig9_modules.png"
    raise SystemExit(f"unknown tutorial {name!r}; expected one of {sorted(COMMANDS)}")


def shrink(src: Path, dst: Path, max_bytes: int = MAX_BYTES) -> int:
    """``src`` as a palette PNG at ``dst`` (narrower until below ``max_bytes``); its size in bytes."""
    from PIL import Image

    image = Image.open(src).convert("RGB")
    width = min(image.width, 1100)
    while True:
        small = image.resize((width, round(image.height * width / image.width)), Image.LANCZOS)
        small.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)
        if dst.stat().st_size < max_bytes or width < 400:
            return dst.stat().st_size
        width = int(width * 0.85)


def main(names: list[str]) -> None:
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")
    OUT.mkdir(parents=True, exist_ok=True)
    for name in names or list(COMMANDS):
        here = os.getcwd()
        with tempfile.TemporaryDirectory(prefix=f"vrs-tutorial-{name}-") as tmp:
            os.chdir(tmp)
            try:
                src = figure(name, Path(tmp))
                size = shrink(src, OUT / f"{name}.png")
            finally:
                os.chdir(here)
        print(f"{name}: {src.name} -> {(OUT / f'{name}.png').relative_to(ROOT)} ({size / 1000:.0f} kB)", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
