"""Read REPORT.md and the metrics behind it: which claims of the paper hold, and where to look.

``vrs reproduce`` runs every scenario of the paper and writes ``reports/REPORT.md`` (each claim
of the paper next to what was measured), ``metrics.csv``, ``metrics/NAME.json`` and
``figures/``. This script reads a report folder: ``reports/`` of the checkout by default, or
the folder given; in a folder without a report it first reproduces two scenarios there
(that takes about a minute: the report's verification and tuning sections run too).
Run ``python examples/read_the_report.py [REPORT_DIR]``.
"""

import csv
import json
import sys
from pathlib import Path

checkout_reports = Path(__file__).resolve().parent.parent / "reports"
folder = Path(sys.argv[1]) if len(sys.argv) > 1 else checkout_reports
if not (folder / "REPORT.md").is_file():
    from vrs_symbolic import reproduce

    reproduce(folder, ["fig6", "fig10"], plots=False)

lines = (folder / "REPORT.md").read_text().splitlines()

# 1. The sections of the report.
print("sections:", "; ".join(line[3:] for line in lines if line.startswith("## ")))

# 2. The claims table, read by its header: scenario | claim | source | measured | reference | holds | ...
start = lines.index(next(line for line in lines if line.startswith("| scenario | claim |")))
header = [cell.strip() for cell in lines[start].strip().strip("|").split("|")]
claims = []
for line in lines[start + 2:]:
    if not line.startswith("|"):
        break  # the table ends at the first line that is not a row
    claims.append(dict(zip(header, (cell.strip() for cell in line.strip().strip("|").split("|")), strict=True)))
failed = [row for row in claims if row["holds"].strip("*") == "no"]
print(f"\n{len(claims)} claims checked, {len(failed)} do not hold:")
for row in failed:
    print(f"  {row['scenario']}: {row['claim']} ({row['source']}): measured {row['measured']}, expected {row['reference']}")

# 3. The same figures, machine-readable: metrics.csv (one row per scenario) and metrics/NAME.json.
with open(folder / "metrics.csv", newline="") as fh:
    rows = {row["scenario"]: row for row in csv.DictReader(fh)}
for name, row in rows.items():
    err = row["mean_pos_err_after_5s_m"]
    print(f"{name:20s} mean module error after 5 s: {float(err):.4f} m" if err else
          f"{name:20s} VRS only, mean cross-track after 5 s: {float(row['vrs_mean_cross_track_after_5s_m']):.4f} m")
name = "fig10" if "fig10" in rows else next(iter(rows))
config = json.loads((folder / "metrics" / f"{name}.json").read_text())["config"]
print(f"\n{name} ran with {config['gains_source']} at {config['control_rate_hz']:g} Hz, seed {config['seed']}, "
      f"readings {config['readings']}")
