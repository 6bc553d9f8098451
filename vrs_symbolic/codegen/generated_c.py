"""CasADi's C for one exported Function, made the bundle's: renamed, helpers static, the float profile,
and a header that documents the calling convention, the ports and the work sizes.
"""

from __future__ import annotations

import os
import re
import tempfile
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca

from vrs_symbolic.codegen import postprocess as pp
from vrs_symbolic.codegen.functions import ExportedFunction

if TYPE_CHECKING:
    from vrs_symbolic.codegen.bundle import BundleConfig

__all__ = ["CASADI_INT", "CASADI_INT_SHARED"]

#: ``casadi_int`` of the generated code: 32 bits on the host and on Cortex-M (CasADi's default
#: ``long long`` would double the constant sparsity tables and use 64-bit arithmetic on the MCU
#: for nothing: the largest index of these Functions is below 100).
CASADI_INT = "int"
#: ``casadi_int`` of the host shared library (``make shared``): CasADi's own, so that
#: ``casadi.external`` can load it (with ``int`` it misreads the sparsity tables and crashes)
CASADI_INT_SHARED = "long long"


def _generate_raw(function: ca.Function, file_stem: str, config: BundleConfig) -> tuple[str, str]:
    """CasADi's own output for one Function, file ``file_stem.c`` / ``.h``."""
    opts = {"with_header": True, "main": False, "mex": False, "casadi_int": CASADI_INT, "verbose": False}
    if config.precision == "float":
        opts["casadi_real"] = "float"
    with tempfile.TemporaryDirectory(prefix="vrs_codegen_") as tmp:
        cg = ca.CodeGenerator(f"{file_stem}.c", opts)
        cg.add(function)
        cg.generate(tmp + os.sep)
        c_text = Path(tmp, f"{file_stem}.c").read_text(encoding="utf-8")
        h_text = Path(tmp, f"{file_stem}.h").read_text(encoding="utf-8")
    return c_text, h_text


def _port_doc(kind: str, index: int, port) -> list[str]:
    lines = [f"  {kind}[{index}] {port.name}[{port.size}]: {port.description}"]
    for j, el in enumerate(port.elements):
        lines.append(f"      [{j:2d}] {el.name:<14} {el.unit:<20} {el.meaning}")
    return lines


def _work_sizes(header: str, c_name: str) -> dict[str, int]:
    """The ``{name}_SZ_ARG/RES/IW/W`` macros of a generated header (what the generated code needs)."""
    sizes = {k: int(v) for k, v in re.findall(re.escape(c_name) + r"_SZ_(ARG|RES|IW|W) (\d+)", header)}
    if set(sizes) != {"ARG", "RES", "IW", "W"}:  # pragma: no cover - CasADi changed its header
        raise RuntimeError(f"codegen: cannot read the work sizes of {c_name} from CasADi's header")
    return sizes


def _required_note(exported: ExportedFunction) -> str:
    names = exported.required_inputs
    return f" (except {', '.join(names)}: {'it' if len(names) == 1 else 'they'} must not be NULL)" if names else ""


def _header_doc(exported: ExportedFunction, c_name: str, config: BundleConfig, sizes: dict[str, int]) -> str:
    convention = (
        "Calling convention (CasADi's): arg[i] points to input i, res[j] to output j; every port is a "
        f"dense column vector of casadi_real ({config.real}). A NULL arg[i] reads as zeros, a NULL res[j] "
        f"is skipped{_required_note(exported)}. Work: arg and res arrays of at least {c_name}_SZ_ARG = {sizes['ARG']} and "
        f"{c_name}_SZ_RES = {sizes['RES']} pointers, iw of {c_name}_SZ_IW = {sizes['IW']} casadi_int and "
        f"w of {c_name}_SZ_W = {sizes['W']} casadi_real (NULL is fine when 0). mem: pass 0 (no memory "
        "objects, no global state: the function is reentrant). Returns 0."
    )
    lines = [
        f"int {c_name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)",
        "",
        *textwrap.wrap(exported.summary, 92),
        "",
        *textwrap.wrap(convention, 92),
        "",
        "Inputs",
    ]
    for i, port in enumerate(exported.inputs):
        lines += _port_doc("arg", i, port)
    lines += ["", "Outputs"]
    for j, port in enumerate(exported.outputs):
        lines += _port_doc("res", j, port)
    for note in exported.notes:
        lines += ["", *textwrap.wrap(note, 92)]
    return pp.comment_block(lines)


def _postprocess_c(text: str, exported: ExportedFunction, c_name: str, config: BundleConfig) -> str:
    text = pp.rename_function(text, exported.function.name(), c_name)
    text = pp.silence_unused_parameters(text)
    text = pp.make_helpers_static(text)
    text = pp.typed_special_constants(text)
    text = _without_zeros_fallback(text, exported, c_name)
    if config.precision == "float":
        text = pp.to_float_profile(text)
        left = pp.double_literals(text) + pp.double_math_calls(text)
        if left:  # pragma: no cover - a CasADi change the passes do not know
            raise RuntimeError(f"codegen: float profile of {c_name} still has double constructs {left[:5]}")
    return text


def _postprocess_h(text: str, exported: ExportedFunction, c_name: str, config: BundleConfig) -> str:
    text = pp.rename_function(text, exported.function.name(), c_name)
    doc = _header_doc(exported, c_name, config, _work_sizes(text, c_name))
    marker = f"int {c_name}(const casadi_real** arg"
    if marker not in text:  # pragma: no cover - CasADi changed its header layout
        raise RuntimeError(f"codegen: cannot find the prototype of {c_name} in CasADi's header")
    text = text.replace(marker, doc + marker, 1)
    return pp.add_include_guard(text, f"{c_name.upper()}_H")


_ZEROS_DEF = re.compile(r"^static const casadi_real casadi_zeros\[(\d+)\] =", re.M)


def _without_zeros_fallback(text: str, exported: ExportedFunction, c_name: str) -> str:
    """Read ``exported.required_inputs`` without CasADi's ``arg[i] ? arg[i] : casadi_zeros`` in the exported
    function's body, and size ``casadi_zeros`` for the inputs that keep the fallback (its own and those of
    every Function it calls): the same code for every non-NULL input, no zeros of a required input's size."""
    f = exported.function
    required = [f.index_in(name) for name in exported.required_inputs]
    if not required:
        return text
    m = next((m for m in _SUB_DEF.finditer(text) if m.group("name") == c_name), None)
    if m is None:  # pragma: no cover - CasADi changed its layout
        raise RuntimeError(f"codegen: cannot find the body of {c_name} in CasADi's C")
    start = m.end() - 1
    end = pp._body_end(text, start)
    body = text[start:end]
    for i in required:
        body, n = re.subn(r"\barg\[" + str(i) + r"\] \? arg\[" + str(i) + r"\] : casadi_zeros\b", f"arg[{i}]", body)
        if n != 1:  # pragma: no cover - CasADi reads the input another way
            raise RuntimeError(f"codegen: {c_name} reads input {f.name_in(i)} {n} times with a zeros fallback, expected 1")
    text = text[:start] + body + text[end:]
    keep = [f.nnz_in(j) for j in range(f.n_in()) if j not in required]
    keep += [g.nnz_in(j) for g in f.find_functions() for j in range(g.n_in())]
    return _ZEROS_DEF.sub(f"static const casadi_real casadi_zeros[{max(keep)}] =", text, count=1)


# A CasADi sub-function definition: its signature comment and its header, up to the opening brace.
_SUB_DEF = re.compile(
    r"^/\* (?P<name>\w+):(?P<sig>\(.*\)->\(.*\)) \*/\n(?P<head>static int (?P<id>casadi_f\d+)\(const casadi_real\*\* arg, "
    r"casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, int mem\) )\{", re.M)
# File-local names a body may use whose meaning differs between files (constants, sparsities, sub-functions).
_FILE_LOCAL = re.compile(r"\bcasadi_(?:c|s|f)\d+\b|\bcasadi_zeros\b")


def share_exported_copies(texts: dict[str, str], names: dict[str, str]) -> dict[str, str]:
    """Where a generated file holds its own copy of another exported Function (CasADi emits a static
    copy of every sub-function, e.g. ``ppc_pid_step`` inside ``vrs_step``), forward the copy to the
    exported symbol, so that one image holds that code once.

    ``texts`` maps each exported C name to its post-processed C text, ``names`` maps CasADi
    Function names to exported C names. A copy is forwarded only when its signature and its body
    are textually those of the exported function and the body uses no file-local constant,
    sparsity or sub-function; otherwise it is left alone (the result is correct either way).
    """
    mains = {}
    for fname, c_name in names.items():
        text = texts[c_name]
        m = next((m for m in _SUB_DEF.finditer(text) if m.group("name") == c_name), None)
        if m is not None:
            brace = m.end() - 1
            mains[fname] = (c_name, m.group("sig"), text[brace:pp._body_end(text, brace)])
    out = {}
    for c_name, text in texts.items():
        for m in reversed(list(_SUB_DEF.finditer(text))):
            target = mains.get(m.group("name"))
            if target is None or target[0] == c_name:
                continue
            brace = m.end() - 1
            end = pp._body_end(text, brace)
            body = text[brace:end]
            if m.group("sig") != target[1] or body != target[2] or _FILE_LOCAL.search(body):
                continue
            forward = (f"/* the exported {target[0]} (the same Function): its code, shared */\n"
                       f"int {target[0]}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
                       f"int mem);\n{m.group('head')}{{\n  return {target[0]}(arg, res, iw, w, mem);\n}}")
            text = text[:m.end("sig") + 4] + forward + text[end:]
        out[c_name] = _drop_unused_helpers(text) if text != texts[c_name] else text
    return out


_HELPER = re.compile(r"^static [^\n(]*?\b(?P<name>casadi_(?!f\d+\b)\w+)\([^)]*\) \{", re.M)


def _drop_unused_helpers(text: str) -> str:
    """Remove the static CasADi helpers (casadi_fmax ...) no code of the file uses any more."""
    while True:
        for m in _HELPER.finditer(text):
            end = pp._body_end(text, m.end() - 1)
            rest = text[:m.start()] + text[end:]
            uses = re.findall(r"\b" + m.group("name") + r"\b", rest)
            if len(uses) <= 1:  # only its "#define casadi_x CASADI_PREFIX(x)"
                text = text[:m.start()] + text[end:].lstrip("\n")
                break
        else:
            return text
