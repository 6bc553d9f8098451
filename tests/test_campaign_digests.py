"""campaign.json digests: the canonical scenario table, and a campaign written before it still resumes."""

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from vrs_symbolic.campaign import trials as campaign_trials
from vrs_symbolic.campaign.digests import DIGEST_SCHEME, legacy_scenario_repr, scenario_digests, scenario_table
from vrs_symbolic.campaign.runner import SPEC_FILE, TRIALS_FILE, load_spec, run_campaign
from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import plan as plan_module

OLD = Path(__file__).parent / "data" / "campaign_before_scheme"
OLD_SOURCE = "/tmp/oldcode/vrs_symbolic/scenarios/fig9.toml"  # where the old code loaded fig9 from (README.md)


def test_the_table_holds_the_law_flat_and_changes_with_any_field():
    sc = load_scenario("fig11")
    table = scenario_table(sc)
    assert "law" not in table and "_base_dir" not in table["path"]
    assert {k: table[k] for k in ("omega_r", "resolution", "mapping", "controller", "lookahead", "reading",
                                  "admittance_reading")} == {
        "omega_r": "vrs", "resolution": "exact", "mapping": "model", "controller": "individual_pid",
        "lookahead": "dynamic", "reading": "product", "admittance_reading": "vector"}
    base = scenario_digests(sc)
    for changed in (sc.with_law(omega_r="heading_rate"), sc.with_law(controller="vrs_asmc"), sc.replace(seed=3),
                    sc.with_law(admittance="compensation")):
        new = scenario_digests(changed)
        assert new[0] != base[0] and new[1] != base[1]
    # the file's place is not its content
    moved = sc.replace(path={**sc.path, "_base_dir": "/elsewhere"})
    assert scenario_digests(moved) == base


def test_the_legacy_repr_is_the_dataclass_repr_of_before():
    # the old dataclass repr, written out by hand from its field list: Scenario(name='fig10', path={...}, ...)
    sc = load_scenario("fig10")
    text = legacy_scenario_repr(sc)
    assert text.startswith("Scenario(name='fig10', path={") and text.endswith(f"source={sc.source!r})")
    assert (", formation='cross9', omega_r='vrs', resolution='exact', mapping='model', controller='vrs_asmc', "
            "baseline_pid=") in text
    assert ", initial_speed=0.0, lookahead='dynamic', reading='product', module_initial_poses=" in text
    assert ", admittance=None, admittance_reading='vector', link_force_noise_n=0.0, " in text


@pytest.fixture
def old_source(monkeypatch):
    """fig9 loaded as the old code loaded it (its ``source``); the campaign setup cache cleared around."""
    real = plan_module.load_scenario

    def load(name):
        sc = real(name)
        return sc.replace(source=OLD_SOURCE) if sc.name == "fig9" else sc

    monkeypatch.setattr(plan_module, "load_scenario", load)
    campaign_trials._setup.cache_clear()
    yield
    campaign_trials._setup.cache_clear()


def test_the_old_campaign_json_matches_the_legacy_digest(old_source):
    saved = json.loads((OLD / SPEC_FILE).read_text())["digests"]
    assert "scheme" not in saved
    sc = campaign_trials.campaign_setup(load_spec(OLD)).scenario  # fig9 with the spec's duration
    assert (sc.name, sc.duration_s, sc.source) == ("fig9", 6.0, OLD_SOURCE)
    assert saved["scenario"] == hashlib.sha256(legacy_scenario_repr(sc).encode()).hexdigest()


def _old_campaign(tmp_path, keep_rows: int, scenario_digest: str | None = None) -> Path:
    out = tmp_path / "camp"
    out.mkdir()
    shutil.copy(OLD / SPEC_FILE, out / SPEC_FILE)
    lines = (OLD / TRIALS_FILE).read_text().splitlines(keepends=True)
    (out / TRIALS_FILE).write_text("".join(lines[:1 + keep_rows]))
    if scenario_digest is not None:
        data = json.loads((out / SPEC_FILE).read_text())
        data["digests"]["scenario"] = scenario_digest
        (out / SPEC_FILE).write_text(json.dumps(data))
    return out


def test_a_campaign_of_before_resumes_to_the_old_results(tmp_path, old_source):
    out = _old_campaign(tmp_path, keep_rows=1)  # trial 0 of the old run kept, trial 1 run now
    run_campaign(load_spec(out), out, workers=1, resume=True, plots=False, progress=False)
    assert (out / TRIALS_FILE).read_text() == (OLD / TRIALS_FILE).read_text()  # the old code's two trials
    digests = json.loads((out / SPEC_FILE).read_text())["digests"]
    assert digests["scheme"] == DIGEST_SCHEME  # rewritten in the current scheme
    assert digests["scenario"] == scenario_digests(campaign_trials.campaign_setup(load_spec(out)).scenario)[0]


def test_a_campaign_of_before_with_another_scenario_is_refused(tmp_path, old_source):
    out = _old_campaign(tmp_path, keep_rows=1, scenario_digest="0" * 64)
    with pytest.raises(ParamError, match="scenario of the campaign"):
        run_campaign(load_spec(out), out, workers=1, resume=True, plots=False, progress=False)
