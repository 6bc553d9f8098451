"""What a campaign's trials are made of, as SHA-256 digests (``campaign.json``'s ``digests``).

A ``--resume`` compares them with the inputs as they are now, so that a gain, scenario, formation
or path file edited between a run and its resume is caught. The scenario's digest is taken of a
canonical table of its fields (:func:`scenario_table`: the law's readings under the TOML's flat
names), not of its Python ``repr``, so that a change of how a :class:`~vrs_symbolic.scenarios.Scenario`
holds its fields does not read as a changed scenario. A ``campaign.json`` written before
(``digests`` without ``"scheme"``) holds the digest of the scenario's ``repr`` of then;
:func:`scenario_digests` gives that one too (:func:`legacy_scenario_repr`), so such a campaign
still resumes, and its manifest is rewritten in the current scheme.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from vrs_symbolic.symbolic.controllers import controller_named

__all__ = ["DIGEST_SCHEME", "input_digests", "scenario_digests", "scenario_table", "legacy_scenario_repr"]

#: ``digests["scheme"]`` of the digests written now (absent: the ``repr`` digests of before).
DIGEST_SCHEME = 2

#: The scenario fields of before the law became one object (issue 22), in their order, with the
#: :class:`~vrs_symbolic.symbolic.controllers.LawOptions` field each law reading now lives in.
_LEGACY_FIELDS = ("name", "path", "title", "paper", "description", "duration_s", "control_rate_hz", "plant_rate_hz",
                  "vrs_substeps", "gains", "formation", "omega_r", "resolution", "mapping", "controller", "baseline_pid",
                  "divergence_bound_m", "initial_pose", "initial_speed", "lookahead", "reading", "module_initial_poses",
                  "speed_noise_mps", "seed", "stick_slip_amplitude", "stick_slip_hold_s", "ground_model", "ground_mean",
                  "overrides", "links_enabled", "admittance", "admittance_reading", "link_force_noise_n",
                  "link_stiffness_scale", "sensors", "claims", "passages", "formation_schedule", "provenance", "source")
_LAW_FIELDS = {"omega_r": "omega_r", "resolution": "resolution", "mapping": "mapping", "controller": "controller",
               "lookahead": "lookahead", "reading": "reading", "admittance_reading": "admittance"}


def _sha256(text: str | bytes) -> str:
    return hashlib.sha256(text.encode("utf-8") if isinstance(text, str) else text).hexdigest()


def _law_values(sc) -> dict:
    """The scenario's law readings under their flat (TOML / former field) names; the controller by
    name when it is the one that name gives, else its ``repr`` (no name says it)."""
    law = sc.law
    out = {flat: getattr(law, attr) for flat, attr in _LAW_FIELDS.items() if attr != "controller"}
    name = law.controller.name
    out["controller"] = name if law.controller == controller_named(name) else repr(law.controller)
    if law.sign_width is not None:
        out["sign_width"] = law.sign_width
    return out


def scenario_table(sc) -> dict:
    """A canonical table of ``sc``'s fields: every field but ``law`` by name, the law's readings
    flat (:data:`_LAW_FIELDS`), the path table without its ``_base_dir`` (the file's place is not its content)."""
    table = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc) if f.repr and f.name != "law"}
    table["path"] = {k: v for k, v in dict(sc.path).items() if k != "_base_dir"}
    return table | _law_values(sc)


def legacy_scenario_repr(sc) -> str:
    """The ``repr`` the scenario ``sc`` had before its law readings became one object (the text
    ``campaign.json`` digests of before were taken of; the path without ``_base_dir``)."""
    table = scenario_table(sc)
    return f"{type(sc).__qualname__}(" + ", ".join(f"{name}={table[name]!r}" for name in _LEGACY_FIELDS) + ")"


def scenario_digests(sc) -> tuple[str, str]:
    """``(current, legacy)`` digests of ``sc``: of its canonical table (:func:`scenario_table`, as
    JSON with sorted keys, other values by ``repr``) and of its former ``repr`` (:func:`legacy_scenario_repr`)."""
    return (_sha256(json.dumps(scenario_table(sc), sort_keys=True, default=repr)),
            _sha256(legacy_scenario_repr(sc)))


def input_digests(setup) -> dict:
    """SHA-256 of what the trials are made of: the gain set, the scenario, the formation and the path.

    Computed from the loaded objects (not the file names), so that a gain or path file edited
    between a run and its ``--resume`` is caught; ``"scheme"``: :data:`DIGEST_SCHEME`.
    """
    points = np.ascontiguousarray(np.asarray(setup.path._points, float))
    return {"scheme": DIGEST_SCHEME,
            "gains": _sha256(json.dumps(setup.gains.to_dict(), sort_keys=True, default=repr)),
            "scenario": scenario_digests(setup.scenario)[0],
            "formation": _sha256(repr(setup.formation)),
            "path": _sha256(points.tobytes() + repr((bool(setup.path._closed), points.shape)).encode())}


def changed_inputs(digests: dict, saved: dict, scenario) -> list[str]:
    """The inputs whose ``saved`` digest (of ``campaign.json``) differs from ``digests`` (of now);
    a ``saved`` of before :data:`DIGEST_SCHEME` is compared with the scenario's legacy digest."""
    now = dict(digests)
    if saved.get("scheme") is None:  # a campaign.json written before the scheme: its scenario digest is of the repr
        now["scenario"] = scenario_digests(scenario)[1]
    return sorted(k for k, v in now.items() if k != "scheme" and k in saved and saved[k] != v)
