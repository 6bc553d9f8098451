"""docs/readings.rst, the page the code cites for the readings of the paper: it exists, is in the
site's table of contents, names every reading option the law offers, and no citation points to a
file the repository does not have."""

import re
from pathlib import Path

from vrs_symbolic.symbolic.frames import ADMITTANCE_READINGS, OMEGA_R_MODES
from vrs_symbolic.symbolic.pursuit import LOOKAHEAD_MODES, LOOKAHEAD_READINGS
from vrs_symbolic.symbolic.smc import MAPPINGS, RESOLUTIONS

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "readings.rst"


def _sources():
    for folder in ("vrs_symbolic", "derivations", "reports"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".toml", ".md") and path.is_file():
                yield path


def test_the_page_is_in_the_site():
    index = (ROOT / "docs" / "index.rst").read_text()
    assert PAGE.is_file()
    assert re.search(r"^\s+readings\s*$", index, re.MULTILINE), "docs/index.rst: readings missing from the toctree"


def test_the_page_names_every_reading_option():
    text = PAGE.read_text()
    options = {"LawOptions.reading": LOOKAHEAD_READINGS, "LawOptions.lookahead": LOOKAHEAD_MODES,
               "LawOptions.admittance": ADMITTANCE_READINGS, "LawOptions.omega_r": OMEGA_R_MODES,
               "LawOptions.resolution": RESOLUTIONS, "LawOptions.mapping": MAPPINGS}
    missing = [f"{field} = {value!r}" for field, values in options.items() for value in values
               if f'"{value}"' not in text]
    assert not missing, f"docs/readings.rst does not name {missing}"
    for name in ("behind_target_curvature", "arrow3-printed", "eq (21)", "eq (26)", "acceleration"):
        assert name in text, name


def test_citations_point_to_the_page_in_the_repository():
    stale = [f"{p.relative_to(ROOT)}:{n}" for p in _sources()
             for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if "READING.md" in line]
    assert not stale, f"cite docs/readings.rst, not READING.md (not in the repository): {stale}"
    cited = sum("docs/readings.rst" in p.read_text(encoding="utf-8") for p in _sources())
    assert cited >= 10
    report = (ROOT / "vrs_symbolic" / "report" / "writer.py").read_text()
    assert "[docs/readings.rst](../docs/readings.rst)" in report, "REPORT.md's readings table must link to the page"
