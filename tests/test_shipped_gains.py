"""Every tuned gain set that ships passes `vrs verify` over its own scenarios' region (issue 26)."""

import pytest

from vrs_symbolic.params import load_gains
from vrs_symbolic.params import REPO_ROOT
from vrs_symbolic.tune.evaluate import UNVERIFIED_TUNED_DIR

from helpers import vrs

SHIPPED_TUNED = sorted((REPO_ROOT / "gains").glob("tuned-*.toml"))


def test_the_unverified_tuned_sets_are_evidence_not_shipped():
    kept = {p.name for p in UNVERIFIED_TUNED_DIR.glob("tuned-*.toml")}
    assert {"tuned-fig9.toml", "tuned-fig9-ipopt.toml", "tuned-fig9-kinematic.toml"} <= kept
    assert not kept & {p.name for p in SHIPPED_TUNED}


@pytest.mark.slow
@pytest.mark.parametrize("path", SHIPPED_TUNED, ids=lambda p: p.stem)
def test_a_shipped_tuned_set_passes_verify_on_its_scenarios(capsys, path):
    cases = [c for c in load_gains(path).provenance.get("cases", [])]
    assert cases, f"{path.name}: no [provenance] cases to verify on"
    for case in cases:
        code, out, err = vrs(capsys, "verify", "--gains", str(path), "--scenario", case)
        assert code == 0, f"{path.name} fails vrs verify --scenario {case}:\n{out}\n{err}"
