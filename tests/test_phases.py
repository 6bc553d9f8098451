"""Progress for every phase of ``vrs reproduce``, ``vrs tune`` and ``vrs campaign`` (issue 26): each
phase is announced by one clean line on stderr as it starts, ``PREFIX: phase K/N NAME``."""

import io
import re

import pytest

from vrs_symbolic.progress import Phases

_LINE = re.compile(r"^(?P<prefix>.+): phase (?P<k>\d+)/(?P<n>\d+) (?P<name>[^:]+)(: .*)?$")


def _phases(err: str, prefix: str) -> list[str]:
    """The phase names announced on stderr by ``prefix``, in order; every such line is one clean line."""
    names = []
    for line in err.splitlines():
        m = _LINE.match(line)
        if m and m["prefix"] == prefix:
            assert "\r" not in line and "\x1b" not in line, repr(line)
            names.append(m["name"])
    return names


def test_phases_print_one_line_each_and_check_their_names():
    stream = io.StringIO()
    phases = Phases(["one", "two", "three"], "demo", stream=stream)
    phases.start("one")
    phases.start("three", "skipping two")
    phases.close()
    lines = stream.getvalue().splitlines()
    assert lines[:2] == ["demo: phase 1/3 one", "demo: phase 3/3 three: skipping two"]
    assert re.fullmatch(r"demo: done in \d+\.\d s", lines[2]) and len(lines) == 3
    with pytest.raises(ValueError, match="name: expected one of the phases"):
        phases.start("four")
    with pytest.raises(ValueError, match="names: expected distinct"):
        Phases(["a", "a"], "demo")
    quiet = io.StringIO()
    off = Phases(["one"], "demo", stream=quiet, enabled=False)
    off.start("one")
    off.close()
    assert quiet.getvalue() == ""


def test_reproduce_announces_every_phase(tmp_path, capsys, monkeypatch):
    """The phases in the order ``reproduce`` runs them, with the sections' work replaced by stand-ins
    (the wiring is under test here; the sections themselves have tests of their own)."""
    import vrs_symbolic.report.run as run

    calls = []

    def stand_in(name, value):
        def f(*args, **kwargs):
            calls.append(name)
            return value
        return f

    for name, value in (("section_tuning", "tuning"), ("section_rate_aware", "rate"), ("section_robust_layer", "robust"),
                        ("repeat_rows", []), ("campaign_summary", {}), ("findings_runs", {}), ("links_comparison", {}),
                        ("links_markdown", "links"), ("experiment_rows", []), ("experiments_markdown", "exp"),
                        ("verification_results", {}), ("verification_markdown", "verify"),
                        ("section_robustness", "robustness"), ("section_passage", "passage"),
                        ("section_left_out", "left out"), ("prebuild_loop_functions", None),
                        ("fair_baseline_markdown", "fair"), ("fair_baseline_runs", None),
                        ("section_nmpc", "nmpc"), ("section_sil", "sil"),
                        ("write_metrics_csv", None)):
        monkeypatch.setattr(run, name, stand_in(name, value), raising=False)
    import vrs_symbolic.sim as sim

    monkeypatch.setattr(sim, "prebuild_loop_functions", stand_in("prebuild", None))
    monkeypatch.setattr(run, "simulate", stand_in("simulate", "result"))
    monkeypatch.setattr(run, "compute_metrics", stand_in("compute_metrics", {"diverged": False}))
    monkeypatch.setattr(run, "rendered_figures", stand_in("rendered_figures", {"fig6_vrs.png": b"png"}))
    monkeypatch.setattr(run, "write_report", lambda results, out, **kw: out / "REPORT.md")
    from vrs_symbolic.scenarios import known_scenarios

    # every scenario (a subset leaves sections out), stand-ins: nothing for the result cache
    run.reproduce(tmp_path, known_scenarios(), workers=1, cache=False)
    err = capsys.readouterr().err
    assert _phases(err, "vrs reproduce") == list(run.REPRODUCE_PHASES)
    assert re.search(r"^vrs reproduce: done in \d+\.\d s$", err, re.MULTILINE)
    for section in ("section_tuning", "section_rate_aware", "section_robust_layer", "section_sil", "section_nmpc",
                    "campaign_summary", "section_passage", "experiment_rows", "fair_baseline_runs"):
        assert section in calls, section
    assert "simulate" in calls and (tmp_path / "figures" / "fig6_vrs.png").is_file()


@pytest.mark.slow
def test_tune_announces_every_phase_after_the_optimisation(tmp_path, capsys):
    from vrs_symbolic.tune.objective import ObjectiveSpec
    from vrs_symbolic.tune.tuner import TUNE_PHASES, prepare_tuning, run_tuning

    setup = prepare_tuning(["exp1"], "K_x,K_y,K_th", spec=ObjectiveSpec(horizon_s=6.0))
    capsys.readouterr()
    run_tuning(setup, method="ipopt", max_iter=1, out=tmp_path / "tuned.toml", heldout=["exp2"])
    err = capsys.readouterr().err
    # every phase but the robust trials (a --robust run's), in order
    assert _phases(err, "vrs tune") == [p for p in TUNE_PHASES if p != "robust trials"]
    assert (tmp_path / "tuned.toml").is_file()
    run_tuning(setup, method="ipopt", max_iter=1, progress=False, evaluate_exact=False)
    assert _phases(capsys.readouterr().err, "vrs tune") == []  # --no-progress: no lines


@pytest.mark.slow
def test_campaign_announces_every_phase(tmp_path, capsys):
    from vrs_symbolic.campaign.runner import CAMPAIGN_PHASES, run_campaign
    from vrs_symbolic.campaign.trials import CampaignSpec

    spec = CampaignSpec("fig10", 2, vary="mass=0.3", seed=7, duration_s=6.0, links=False, chunk_size=1)
    run_campaign(spec, tmp_path / "c", workers=1)
    err = capsys.readouterr().err
    assert _phases(err, "campaign fig10") == list(CAMPAIGN_PHASES)
    assert "campaign fig10: 2/2 trials" in err  # the trials' own progress lines stay
    run_campaign(spec, tmp_path / "quiet", workers=1, progress=False, plots=False)
    assert _phases(capsys.readouterr().err, "campaign fig10") == []


def test_admittance_tuning_announces_its_phases(tmp_path, capsys, monkeypatch):
    """``vrs tune --params M_a,B_a`` (its own CMA-ES on exact linked runs) has two phases; the
    optimisation is replaced by a stand-in here (the wiring is under test)."""
    from types import SimpleNamespace

    import vrs_symbolic.params as params
    import vrs_symbolic.tune.admittance as admittance
    from helpers import vrs

    opt = SimpleNamespace(value0=2.0, value=1.0, n_evaluations=3, wall_time_s=0.1)
    tuned = SimpleNamespace(admittance=SimpleNamespace(M_a=200.0, B_a=150.0))
    monkeypatch.setattr(admittance, "tune_admittance", lambda *a, **k: (tuned, opt))
    written = []
    monkeypatch.setattr(params, "save_gains", lambda gs, path: written.append(path))
    code, out, err = vrs(capsys, "tune", "--scenario", "exp1", "--params", "M_a,B_a", "--file", tmp_path / "a.toml")
    assert code == 0 and written == [str(tmp_path / "a.toml")], err
    assert _phases(err, "vrs tune") == ["optimisation", "write gains"]
    code, out, err = vrs(capsys, "tune", "--scenario", "exp1", "--params", "M_a,B_a", "--file", tmp_path / "b.toml",
                         "--no-progress")
    assert code == 0 and _phases(err, "vrs tune") == []
