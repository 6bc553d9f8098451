"""Render and write the C bundle: generated C, wrapper, layout header, Makefile, example, README.

:func:`render_bundle` is pure (configuration in, ``{file name: text}`` out, byte-identical for
the same configuration: no time stamps); :func:`~vrs_symbolic.codegen.bundle.write_bundle` puts the files into a folder
without ever leaving a half-written file and without touching the folder's other files.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Mapping

import casadi as ca

from vrs_symbolic import __version__
from vrs_symbolic.codegen import postprocess as pp
from vrs_symbolic.codegen.functions import (
    ExportedFunction,
    ExportOptions,
    exported_functions,
    graph_digest,
    layout_digest,
    parameter_layouts,
)
from vrs_symbolic.codegen.generated_c import (CASADI_INT, CASADI_INT_SHARED, _generate_raw, _postprocess_c, _postprocess_h,
                                             share_exported_copies)
from vrs_symbolic.codegen.onboard import PATH_TABLE_POINTS
from vrs_symbolic.codegen.writing import write_bundle
from vrs_symbolic.params import AdmittanceParams, GainSet, ModelParams, ModuleGains, PursuitGains, RateAwareGains, RobustGains
from vrs_symbolic.symbolic.frames import ADMITTANCE_MAX_LINKS

__all__ = ["PRECISIONS", "BundleConfig", "Bundle", "render_bundle", "write_bundle", "generate_bundle",
           "validate_prefix"]

PRECISIONS = ("double", "float")
_PREFIX_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def validate_prefix(prefix: str) -> str:
    """A C identifier prefix: a letter, then letters, digits, ``_`` (not ``casadi...``)."""
    if not isinstance(prefix, str) or not _PREFIX_RE.match(prefix):
        raise ValueError(
            f"prefix: expected a C identifier prefix (a letter, then letters, digits or '_'), got {prefix!r}"
        )
    if prefix.lower().startswith("casadi"):
        raise ValueError(f"prefix: {prefix!r} would clash with CasADi's internal casadi_* symbols")
    from vrs_symbolic.limits import check_count

    check_count(f"prefix: length of {prefix[:40]!r}", len(prefix), "codegen.prefix_length")  # C names and file names
    return prefix


@dataclass(frozen=True)
class BundleConfig:
    """What to generate.

    Parameters
    ----------
    precision : {"double", "float"}, default "double"
        ``"double"``: the host profile; ``"float"``: the MCU profile (f-suffixed math).
    prefix : str, optional
        Prefix of every C symbol and file name (default ``"vrs_"``).
    options : ExportOptions
        Variants of the symbolic laws (the simulator's options of the same names).
    gains : GainSet
        Gain set whose values the example ``main.c`` uses (the build itself takes gains as
        inputs: any tuned gain set works with the same objects).
    dt : float, default 0.1
        Control period the example uses, s.
    """

    precision: str = "double"
    prefix: str = "vrs_"
    options: ExportOptions = field(default_factory=ExportOptions)
    gains: GainSet = field(default_factory=GainSet)
    dt: float = 0.1

    def __post_init__(self) -> None:
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision: expected one of {PRECISIONS}, got {self.precision!r}")
        validate_prefix(self.prefix)
        if not (self.dt > 0):
            raise ValueError(f"dt: expected > 0, got {self.dt!r}")

    @property
    def real(self) -> str:
        return "double" if self.precision == "double" else "float"

    @property
    def upper(self) -> str:
        return self.prefix.upper()


@dataclass
class Bundle:
    """A rendered bundle: files by name, the exported Functions and the provenance record.

    Attributes
    ----------
    config : BundleConfig
        What was generated.
    files : dict of str to str
        File name -> text (C sources, headers, Makefile, README.md, provenance).
    functions : tuple of ExportedFunction
        The exported CasADi Functions with their C names and ports.
    provenance : dict
        Toolkit version, options, gains digest, Function digests.
    directory : pathlib.Path or None
        Where the bundle was written; ``None`` until then.
    """

    config: BundleConfig
    files: dict[str, str]
    functions: tuple[ExportedFunction, ...]
    provenance: dict
    directory: Path | None = None

    def c_name(self, key: str) -> str:
        return self.config.prefix + key

    @property
    def library_name(self) -> str:
        return f"lib{self.config.prefix}bundle"

    def function(self, key: str) -> ExportedFunction:
        for f in self.functions:
            if f.key == key:
                return f
        raise KeyError(f"bundle has no function {key!r}; it has {[f.key for f in self.functions]}")


# --- provenance ------------------------------------------------------------------------------

def _provenance_record(config: BundleConfig, functions) -> dict:
    graphs = {config.prefix + f.key: graph_digest(f.function) for f in functions}
    bundle_blob = ";".join(f"{k}:{v}" for k, v in sorted(graphs.items()))
    import hashlib

    return {
        "toolkit": f"vrs-symbolic {__version__}",
        "casadi": ca.__version__,
        "precision": config.precision,
        "casadi_real": config.real,
        "casadi_int": CASADI_INT,
        "casadi_int_shared": CASADI_INT_SHARED,
        "prefix": config.prefix,
        "options": config.options.describe(),
        "graph_sha256": graphs,
        "bundle_graph_sha256": hashlib.sha256(bundle_blob.encode()).hexdigest(),
        "layout_sha256": layout_digest(config.options),
        "layouts": {k: list(v) for k, v in parameter_layouts(config.options).items()},
        "command": _command_line(config),
    }


def _command_line(config: BundleConfig) -> str:
    opts = config.options
    parts = ["vrs codegen --out DIR", f"--precision {config.precision}", f"--prefix {config.prefix}"]
    defaults = ExportOptions()
    if opts.resolution != defaults.resolution:
        parts.append(f"--resolution {opts.resolution}")
    if opts.mapping != defaults.mapping:
        parts.append(f"--mapping {opts.mapping}")
    if opts.lookahead != defaults.lookahead:
        parts.append(f"--lookahead {opts.lookahead}")
    if opts.reading != defaults.reading:
        parts.append(f"--reading {opts.reading}")
    if opts.rate_aware.any or opts.speed_cap or opts.robust.any:
        parts.append(f"--gains {gain_set_name(config.gains)}")
    return " ".join(parts)


def _provenance_lines(record: dict, graphs: Mapping[str, str] | None = None) -> list[str]:
    lines = [
        "Generated by vrs codegen -- do not edit (regenerate instead).",
        f"toolkit: {record['toolkit']}; casadi: {record['casadi']}",
        f"precision: {record['precision']} (casadi_real = {record['casadi_real']}, casadi_int = {record['casadi_int']}); "
        f"prefix: {record['prefix']}",
        f"laws: {record['options']}",
    ]
    if graphs:
        for name, digest in graphs.items():
            lines.append(f"graph sha256 ({name}): {digest}")
    lines.append(f"bundle graph sha256: {record['bundle_graph_sha256']}")
    lines.append(f"layout sha256: {record['layout_sha256']}")
    lines.append(f"command: {record['command']}")
    return lines


# --- layout header, wrapper, Makefile, example, README ---------------------------------------

def _c_literal(value: float, config: BundleConfig) -> str:
    text = repr(float(value))
    if "e" not in text and "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return text + ("F" if config.precision == "float" else "")


def _layout_header(config: BundleConfig) -> str:
    pu = config.upper
    lines = [
        f"/* {config.prefix}layout.h: sizes and entry indices of every parameter and state vector. */",
        f"#ifndef {pu}LAYOUT_H",
        f"#define {pu}LAYOUT_H",
        "",
    ]
    for stem, names in parameter_layouts(config.options).items():
        lines.append(f"#define {pu}{stem}_SIZE {len(names)}")
        macro_names = [f"{pu}{stem}_{n.upper()}" for n in names]
        if len(set(macro_names)) != len(macro_names):  # pragma: no cover - e.g. fields "m" and "M"
            raise RuntimeError(f"codegen: layout {stem} has names that collide when upper-cased: {names}")
        for i, macro in enumerate(macro_names):
            lines.append(f"#define {macro} {i}")
        lines.append("")
    lines.append(f"#endif /* {pu}LAYOUT_H */")
    return "\n".join(lines) + "\n"


def _range_checks(block, array: str, macro_stem: str, config: BundleConfig, name_prefix: str = "") -> tuple[str, str]:
    """C condition fragments ``|| !(x > 0)`` for the ranges the dataclass enforces, and prose."""
    pu = config.upper
    terms, doc = [], []
    for name in block.layout():
        idx = f"{array}[{pu}{macro_stem}_{(name_prefix + name).upper()}]"
        if name in block._positive:
            terms.append(f"!({idx} > 0)")
            doc.append(f"{name} > 0")
        elif name in block._nonnegative:
            terms.append(f"!({idx} >= 0)")
            doc.append(f"{name} >= 0")
    return terms, doc


def _module_range_checks(config: BundleConfig) -> tuple[str, str]:
    t1, d1 = _range_checks(ModuleGains, "config->gains", "MODULE_GAINS", config)
    t2, d2 = _range_checks(ModelParams, "config->model", "MODEL", config)
    if config.options.rate_aware.kinematic:
        t3, d3 = _range_checks(RateAwareGains, "config->gains", "MODULE_GAINS", config)
        t1, d1 = t1 + t3, d1 + d3
    if config.options.robust.any:
        t3, d3 = _range_checks(RobustGains, "config->gains", "MODULE_GAINS", config, name_prefix="robust_")
        t1, d1 = t1 + t3, d1 + d3
    return _join_terms(t1 + t2), ", ".join(d1 + d2)


def _pursuit_range_checks(config: BundleConfig) -> tuple[str, str]:
    pu = config.upper
    terms, doc = _range_checks(PursuitGains, "config->pursuit", "PURSUIT", config)
    p = "config->pursuit"
    # PursuitGains.__post_init__ also orders the clamps and the speed limits.
    terms += [f"!({p}[{pu}PURSUIT_L_MIN] < {p}[{pu}PURSUIT_L_MAX])",
              f"!({p}[{pu}PURSUIT_V_MIN] <= {p}[{pu}PURSUIT_V_MAX])"]
    doc += ["L_min < L_max", "v_min <= v_max"]
    return _join_terms(terms), ", ".join(doc)


def _admittance_range_checks(config: BundleConfig) -> tuple[str, str]:
    terms, doc = _range_checks(AdmittanceParams, "config->admittance", "ADMITTANCE", config)
    return _join_terms(terms), ", ".join(doc)


def _onboard_range_checks(config: BundleConfig) -> str:
    """The module's and the admittance's range checks on an onboard_config."""
    t1, _ = _range_checks(ModuleGains, "config->gains", "MODULE_GAINS", config)
    t2, _ = _range_checks(ModelParams, "config->model", "MODEL", config)
    t3, _ = _range_checks(AdmittanceParams, "config->admittance", "ADMITTANCE", config)
    t4 = _range_checks(RateAwareGains, "config->gains", "MODULE_GAINS", config)[0] if config.options.rate_aware.kinematic else []
    return _join_terms(t1 + t4 + t2 + t3)


def _join_terms(terms: list[str]) -> str:
    return "".join(f" ||\n      {t}" for t in terms)


def _speed_cap_fragments(config: BundleConfig, functions) -> dict[str, str]:
    """The wrapper's ``speed_cap`` input of ``pursuit_update`` (empty without the speed cap).

    With ``speed_cap`` the generated ``ppc_pid_step`` takes an eighth input: the wrapper gets a
    ``speed_cap`` field in its input struct, checks it finite and passes it as ``arg[7]``.
    """
    p, pu = config.prefix, config.upper
    ppc = next(f.function for f in functions if f.key == "ppc_pid_step")
    expected_inputs = 8 if config.options.speed_cap else 7
    if ppc.n_in() != expected_inputs:  # pragma: no cover - symbolic/pursuit.py and the wrapper out of step
        raise RuntimeError(f"codegen: ppc_pid_step has {ppc.n_in()} inputs, the wrapper passes {expected_inputs}")
    if not config.options.speed_cap:
        return {"field": "", "finite": "", "arg": "", "doc": ""}
    return {"field": (f"\n  /** formation-aware speed cap of eq (6), index with {pu}SPEED_CAP_*: v_module_max (m/s), "
                      "l_max (m),\n   *  then the path curvature kappa_j (1/m) and the distance d_j (m) of each preview "
                      f"point (finite) */\n  {p}real speed_cap[{pu}SPEED_CAP_SIZE];"),
            "finite": f" ||\n      !{p}all_finite(input->speed_cap, {pu}SPEED_CAP_SIZE)",
            "arg": "\n  arg[7] = input->speed_cap;",
            "doc": (f" This bundle has the formation-aware speed cap of eq (6): set `speed_cap[]` of\n"
                    f"`{p}pursuit_input` every period (v_module_max, l_max, then the previewed path curvatures\n"
                    f"and distances; `{pu}SPEED_CAP_*` in `{p}layout.h`).")}


def _template(name: str) -> str:
    return resources.files("vrs_symbolic.codegen").joinpath("templates", name).read_text(encoding="utf-8")


def _fill(template: str, values: Mapping[str, str], where: str) -> str:
    for key, value in values.items():
        template = template.replace(f"@@{key}@@", value)
    left = sorted(set(re.findall(r"@@([A-Z_]+)@@", template)))
    if left:  # pragma: no cover - a template and this module out of step
        raise RuntimeError(f"codegen: template {where} has unfilled placeholders {left}")
    return template


def gain_set_name(gains: GainSet) -> str:
    """The gain set's name as the bundle records it: its file stem, not its path (the bundle must
    not depend on where the checkout lives)."""
    source = str(gains.source)
    return Path(source).stem if source.endswith(".toml") else source


def module_gain_vector(config: BundleConfig):
    """The ``gains`` vector of ``module_step`` for the bundle's gain set and options (the module
    gains, then the rate-aware numbers when the exported controller has that layer)."""
    gs = config.gains
    return config.options.controller.parameter_vector(gs.module, None, gs.rate_aware, gs.robust)


def _indexed_assignments(target: str, stem: str, names, values, config: BundleConfig) -> list[str]:
    """``  target[PU_STEM_NAME] = value;  (name)`` lines: a vector filled by its index macros."""
    if len(names) != len(values):  # pragma: no cover - layouts and vectors out of step
        raise RuntimeError(f"codegen: {stem} has {len(names)} names and {len(values)} values")
    return [f"  {target}[{config.upper}{stem}_{n.upper()}] = {_c_literal(v, config)};" for n, v in zip(names, values)]


def _example_assignments(config: BundleConfig) -> dict[str, str]:
    """main.c's configuration, entry by entry with the index macros of the layout header."""
    import math

    from vrs_symbolic.symbolic.loop import V_HOLD

    layouts = parameter_layouts(config.options)
    lines = (_indexed_assignments("config.gains", "MODULE_GAINS", layouts["MODULE_GAINS"], module_gain_vector(config), config)
             + _indexed_assignments("config.model", "MODEL", layouts["MODEL"], config.gains.model.to_vector(), config))
    admittance = _indexed_assignments("onboard.admittance", "ADMITTANCE", layouts["ADMITTANCE"],
                                      config.gains.admittance.to_vector(), config)
    return {"CONFIG_ASSIGNMENTS": "\n".join(lines), "ADMITTANCE_ASSIGNMENTS": "\n".join(admittance),
            "V_HOLD": _c_literal(V_HOLD, config), "PI": _c_literal(math.pi, config),
            "HALF_PI": _c_literal(math.pi / 2, config)}


def _initializer(values, config: BundleConfig) -> str:
    return "{" + ", ".join(_c_literal(v, config) for v in values) + "}"


def render_bundle(config: BundleConfig | None = None) -> Bundle:
    """Generate every file of the bundle in memory.

    Returns
    -------
    Bundle
        ``files`` maps file names (flat folder) to their text; ``provenance`` is the record
        the headers print (also written as ``MANIFEST.json``).
    """
    if config is not None and not isinstance(config, BundleConfig):
        raise TypeError(f"config: expected a BundleConfig or None, got {type(config).__name__}: {config!r:.60}")
    config = config or BundleConfig()
    functions = exported_functions(config.options)
    record = _provenance_record(config, functions)
    p, pu = config.prefix, config.upper
    files: dict[str, str] = {}
    gen_srcs, hdrs = [], []
    for exported in functions:
        c_name = exported.c_name(p)
        raw_c, raw_h = _generate_raw(exported.function, c_name, config)
        head = _provenance_lines(record, {c_name: record["graph_sha256"][c_name]})
        files[f"{c_name}.c"] = pp.comment_block(head) + _postprocess_c(raw_c, exported, c_name, config)
        files[f"{c_name}.h"] = pp.comment_block(head) + _postprocess_h(raw_h, exported, c_name, config)
        gen_srcs.append(f"{c_name}.c")
        hdrs.append(f"{c_name}.h")
    # one copy of each exported Function's code in an image (vrs_step calls the exported ppc_pid_step)
    shared = share_exported_copies({f.c_name(p): files[f"{f.c_name(p)}.c"] for f in functions},
                                   {f.function.name(): f.c_name(p) for f in functions})
    files.update({f"{c_name}.c": text for c_name, text in shared.items()})
    bundle_head = _provenance_lines(record)
    c_prov = pp.comment_block(bundle_head).rstrip("\n")
    files[f"{p}layout.h"] = c_prov + "\n" + _layout_header(config)
    module_checks, module_doc = _module_range_checks(config)
    pursuit_checks, pursuit_doc = _pursuit_range_checks(config)
    admittance_checks, admittance_doc = _admittance_range_checks(config)
    common = {"P": p, "PU": pu, "PROVENANCE": c_prov, "REAL": config.real, "PRECISION": config.precision}
    speed_cap = _speed_cap_fragments(config, functions)
    files[f"{p}module.h"] = _fill(_template("module.h.in"), {
        **common, "MODULE_RANGES_DOC": _wrap_doc(module_doc), "PURSUIT_RANGES_DOC": _wrap_doc(pursuit_doc),
        "ADMITTANCE_RANGES_DOC": admittance_doc, "ADMITTANCE_MAX_LINKS": str(ADMITTANCE_MAX_LINKS),
        "PURSUIT_SPEED_CAP_FIELD": speed_cap["field"], "PATH_TABLE_POINTS": str(PATH_TABLE_POINTS)}, "module.h.in")
    files[f"{p}module.c"] = _fill(_template("module.c.in"), {
        **common, "MODULE_RANGE_CHECKS": module_checks, "PURSUIT_RANGE_CHECKS": pursuit_checks,
        "ADMITTANCE_RANGE_CHECKS": admittance_checks, "PURSUIT_SPEED_CAP_FINITE": speed_cap["finite"],
        "PURSUIT_SPEED_CAP_ARG": speed_cap["arg"], "ONBOARD_RANGE_CHECKS": _onboard_range_checks(config)},
        "module.c.in")
    hdrs += [f"{p}layout.h", f"{p}module.h"]
    gains_name = gain_set_name(config.gains)
    files["main.c"] = _fill(_template("main.c.in"), {
        **common, "GAINS_SOURCE": gains_name, "MODULE_GAINS_INIT": _initializer(module_gain_vector(config), config),
        "MODEL_INIT": _initializer(config.gains.model.to_vector(), config), "DT": _c_literal(config.dt, config),
        **_example_assignments(config)},
        "main.c.in")
    entries = []
    for exported in functions:
        n = exported.c_name(p)
        entries.append(f'  {{"{exported.key}", {n}, {n}_n_in, {n}_n_out, {n}_sparsity_in, {n}_sparsity_out, {n}_work}},')
    files[f"{p}parity.c"] = _fill(_template("parity.c.in"), {
        **common, "FUNCTION_LIST": ", ".join(f.key for f in functions),
        "INCLUDES": "\n".join(f'#include "{h}"' for h in hdrs if h != f"{p}module.h" and h != f"{p}layout.h"),
        "ENTRIES": "\n".join(entries), **_parity_limits(functions)}, "parity.c.in")
    files["Makefile"] = _fill(_template("Makefile.in"), {
        **common, "PROVENANCE": pp.comment_block(bundle_head, "hash").rstrip("\n"),
        "GEN_SRCS": " ".join(gen_srcs), "HDRS": " ".join(hdrs), "CASADI_INT_SHARED": CASADI_INT_SHARED}, "Makefile.in")
    files["README.md"] = _fill(_template("README.md.in"), {
        **common, "PROVENANCE": pp.comment_block(bundle_head, "html").rstrip("\n"),
        "FUNCTION_TABLE": _function_table(functions, config), "COMMAND": record["command"],
        "GAINS_SOURCE": gains_name, "PURSUIT_SPEED_CAP_DOC": speed_cap["doc"]}, "README.md.in")
    manifest = {"provenance": record, "files": sorted(files) + ["MANIFEST.json"]}
    files["MANIFEST.json"] = json.dumps(manifest, indent=2) + "\n"
    return Bundle(config, files, functions, record)


def _parity_limits(functions) -> dict[str, str]:
    """Buffer sizes of the parity harness: the largest ports, records and work of the exported Functions
    (at least the fixed sizes the harness had before the path table: 16 ports, 128 values, 1024 work)."""
    fs = [e.function for e in functions]
    ports = max([16] + [max(f.sz_arg(), f.sz_res()) for f in fs])
    values = max([128] + [max(f.nnz_in(), f.nnz_out()) for f in fs])
    work = max([1024] + [max(f.sz_iw(), f.sz_w()) for f in fs])
    return {"PARITY_MAX_PORTS": str(ports), "PARITY_MAX_VALUES": str(values), "PARITY_MAX_WORK": str(work)}


def _wrap_doc(text: str, width: int = 88) -> str:
    """Wrap a ", "-separated list for a C comment without splitting an item."""
    lines, line = [], ""
    for item in text.split(", "):
        candidate = f"{line}, {item}" if line else item
        if line and len(candidate) > width:
            lines.append(line + ",")
            line = item
        else:
            line = candidate
    lines.append(line)
    return "\n *  ".join(lines)


def _function_table(functions, config: BundleConfig) -> str:
    rows = ["| C function | inputs | outputs | what |", "|---|---|---|---|"]
    for exported in functions:
        ins = ", ".join(f"{p.name}[{p.size}]" for p in exported.inputs)
        outs = ", ".join(f"{p.name}[{p.size}]" for p in exported.outputs)
        rows.append(f"| `{exported.c_name(config.prefix)}` | {ins} | {outs} | {exported.summary} |")
    return "\n".join(rows)


def generate_bundle(out_dir: str | os.PathLike, config: BundleConfig | None = None) -> Bundle:
    """Render the bundle for ``config`` and write it into ``out_dir`` (see :func:`~vrs_symbolic.codegen.bundle.write_bundle`).

    Parameters
    ----------
    out_dir : str or path-like
        Folder of the bundle (created; the files are written atomically).
    config : BundleConfig, optional
        What to generate; default ``BundleConfig()`` (double precision, prefix ``vrs_``).

    Returns
    -------
    Bundle
        The bundle, with ``directory`` set.

    Examples
    --------
    >>> from vrs_symbolic import BundleConfig, generate_bundle
    >>> bundle = generate_bundle("c-out", BundleConfig(precision="float"))  # doctest: +SKIP
    >>> sorted(bundle.files)[:3]  # doctest: +SKIP
    """
    bundle = render_bundle(config)
    write_bundle(bundle, out_dir)
    return bundle
