"""docs/formats.rst names every key the loaders accept and every metrics.json key of the contract.

The key sets are the loaders' own (an unknown key is an error that lists them), so a key added to
a loader and not to the page fails here.
"""

from pathlib import Path

import vrs_symbolic.formation as formation
import vrs_symbolic.params as params
import vrs_symbolic.scenarios as scenarios
from vrs_symbolic.metrics import METRIC_KEYS

PAGE = (Path(__file__).resolve().parent.parent / "docs" / "formats.rst").read_text(encoding="utf-8")


def _missing(keys) -> list[str]:
    return sorted(k for k in keys if f"``{k}``" not in PAGE and f"[{k}]" not in PAGE)


def test_every_scenario_key_is_on_the_page():
    sets = [v for k, v in vars(scenarios).items() if k.endswith("_KEYS") and isinstance(v, (set, frozenset, tuple))]
    assert len(sets) >= 8
    assert _missing(set().union(*sets)) == []


def test_every_formation_key_is_on_the_page():
    assert _missing(set(formation.LINK_KEYS) | set(formation._SLOT_KEYS) | set(formation._TOP_KEYS) - {"link", "slot"}) == []


def test_every_gain_entry_is_on_the_page():
    blocks = [params.PursuitGains, params.ModuleGains, params.AdmittanceParams, params.ModelParams, params.PlantParams,
              params.RateAwareGains]
    keys = {k for b in blocks for k in b.layout()} | set(params.RateAwareOptions.__dataclass_fields__)
    assert _missing(keys) == []


def test_every_metric_of_the_contract_is_on_the_page():
    assert _missing([k for k in METRIC_KEYS]) == []
