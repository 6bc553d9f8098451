"""Every script of examples/ runs to the end and prints what its tutorial says it prints."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import checkout_env

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ROOT = EXAMPLES.parent

# script -> patterns its output must contain
EXPECTED = {
    "own_formation.py": [r"diamond4: 4 modules", r"diverged: False", r"animation: .*animation\.gif"],
    "own_path.py": [r"closed: True", r"VRS only: one lap in [\d.]+ s \(reached the end: True\)",
                    r"cross9: [\d.]+ s, reached the end: True", r"30 s only: 30\.0 s simulated"],
    "stable_at_my_rate.py": [r"10 Hz: 2 violation", r"20 Hz: 1 violation", r"violation: discrete_trajectories: at 20 Hz",
                             r"50 Hz: OK", r"50 Hz: stable up to v_r = 25\.0 m/s"],
    "tune_for_my_formation.py": [r"tuned: K_x=", r"paper: mean module error", r"tuned: mean module error"],
    "export_to_my_mcu.py": [r"vrs_status vrs_module_update", r"NaN measurement: status \d+ \(rejected\)",
                            r"largest module state difference"],
    "robust_for_my_fleet.py": [r"bounded: \d+ of 40 = [\d.]+ \(95 % interval \[[\d.]+, [\d.]+\]\)",
                               r"driver resistance_scale: rho = ", r"replay identical: True", r"ecdf_error\.png"],
    "read_the_report.py": [r"sections: Readings of the paper used", r"claims checked, \d+ do not hold",
                           r"fig10 ran with"],
}
SLOW = {"own_formation.py", "own_path.py", "tune_for_my_formation.py", "robust_for_my_fleet.py", "export_to_my_mcu.py",
        "stable_at_my_rate.py"}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(EXPECTED)


def _run(script: str, tmp_path: Path) -> str:
    env = checkout_env(MPLBACKEND="Agg")
    args = [sys.executable, str(EXAMPLES / script)]
    # as the pages say: no argument, from a folder of one's own (outputs go under it)
    proc = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


# What a page shows a script printing: "``python examples/X.py`` prints" (or a literalinclude of
# X.py and "prints ...:"), then a text block. Wall times and file sizes vary from run to run.
_PRINTS = re.compile(r"(?:``python examples/(?P<a>[\w.]+\.py)``|literalinclude:: \.\./\.\./examples/(?P<b>[\w.]+\.py)"
                     r"(?:\n[^\n]+)*\n\n(?:[^\n]+\n)*?[^\n]*)prints[^\n]*(?:\n[^\n]+)*\n\n"
                     r"\.\. code-block:: text\n\n(?P<block>(?:   [^\n]*\n|\n)+)")
_VOLATILE = (re.compile(r"[\d.]+ s\)$"), re.compile(r"\([\d.]+ MB\)$"))


def _printed_on_pages() -> dict[str, list[str]]:
    pages = {}
    for page in sorted((ROOT / "docs").rglob("*.rst")):
        for m in _PRINTS.finditer(page.read_text(encoding="utf-8")):
            lines = [line[3:] for line in m["block"].splitlines() if line.strip()]
            pages.setdefault(m["a"] or m["b"], []).extend(lines)
    return pages


def _masked(line: str) -> str:
    for pattern in _VOLATILE:
        line = pattern.sub("<varies>", line)
    return line.rstrip()


def test_pages_show_printed_output_of_known_examples():
    shown = _printed_on_pages()
    assert set(shown) <= set(EXPECTED)
    # every tutorial that shows an example's output is checked against a run of it below
    assert {"own_formation.py", "own_path.py", "stable_at_my_rate.py", "tune_for_my_formation.py",
            "export_to_my_mcu.py"} <= set(shown)


@pytest.mark.parametrize("script", [pytest.param(s, marks=pytest.mark.slow) if s in SLOW else s
                                    for s in sorted(EXPECTED)])
def test_example_runs(script, tmp_path):
    if script == "export_to_my_mcu.py" and not (shutil.which("cc") and shutil.which("make")):
        pytest.skip("no C compiler or make on PATH")
    if script == "read_the_report.py" and not (ROOT / "reports" / "REPORT.md").is_file():
        pytest.skip("no reports/REPORT.md in this checkout")
    out = _run(script, tmp_path)
    for pattern in EXPECTED[script]:
        assert re.search(pattern, out), f"{script}: {pattern!r} not in\n{out}"
    # what the docs say it prints, it prints (followed literally, from the page's own folder)
    printed = {_masked(line.strip()) for line in out.splitlines()}
    missing = [line for line in _printed_on_pages().get(script, []) if _masked(line.strip()) not in printed]
    assert not missing, f"{script}: the docs show lines it does not print: {missing}\nit printed:\n{out}"


def test_read_the_report_counts_the_claims_table(tmp_path):
    """The example's claim counts are those of REPORT.md's claims table, counted here by line."""
    report = ROOT / "reports" / "REPORT.md"
    if not report.is_file():
        pytest.skip("no reports/REPORT.md in this checkout")
    lines = report.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| scenario | claim |"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("| `"):
            break
        rows.append(line)
    n_no = sum(1 for line in rows if line.split(" | ")[5] == "**no**")  # the sixth column: holds
    assert len(rows) > 10 and n_no > 0
    out = _run("read_the_report.py", tmp_path)
    assert f"{len(rows)} claims checked, {n_no} do not hold:" in out
