"""Post-processing of CasADi's generated C: strict-warning clean, float profile, provenance.

CasADi's raw output does not compile under ``-Wall -Wextra -Werror -pedantic`` (unused ``iw``,
``w``, ``mem`` parameters) and, with ``casadi_real`` = float, still calls the double math
functions and writes double literals (``1.``), which promote every float operation to double
(``-Wdouble-promotion``) and pull the soft-double library into a Cortex-M4F image. The passes
here fix that textually, on code only (comments and strings are left alone):

* :func:`rename_function` gives the exported symbols their prefixed names;
* :func:`silence_unused_parameters` adds ``(void)name;`` for each unused parameter;
* :func:`make_helpers_static` gives CasADi's internal helpers (``casadi_fabs`` ...) internal
  linkage, so they neither clash between files nor appear as exported symbols;
* :func:`to_float_profile` maps math calls to their ``f``-suffixed versions and suffixes every
  floating literal with ``F``.

Every pass is a pure function of the text, so the same Function gives the same bytes.
"""

from __future__ import annotations

import re

__all__ = [
    "split_code",
    "map_code",
    "rename_function",
    "silence_unused_parameters",
    "make_helpers_static",
    "to_float_profile",
    "typed_special_constants",
    "double_literals",
    "double_math_calls",
    "add_include_guard",
    "comment_block",
    "MATH_FUNCTIONS",
]

#: C99 <math.h> functions that have an ``f``-suffixed float version.
MATH_FUNCTIONS = (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
    "atanh", "exp", "exp2", "expm1", "log", "log1p", "log10", "log2", "sqrt", "cbrt", "fabs", "fmin",
    "fmax", "fmod", "pow", "hypot", "floor", "ceil", "round", "trunc", "erf", "erfc", "copysign",
)

# Comments, string and character literals: the parts of C text no pass may touch.
_NON_CODE = re.compile(r"(/\*.*?\*/|//[^\n]*|\"(?:\\.|[^\"\\\n])*\"|'(?:\\.|[^'\\\n])*')", re.S)
# A floating literal without suffix: 1. / 1.5 / .5 / 1e-3 / 9.99e-07, not part of an identifier
# or of a dotted version number.
_FLOAT_LITERAL = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")
_MATH_CALL = re.compile(r"(?<![\w.])(" + "|".join(MATH_FUNCTIONS) + r")(\s*\()")
# A function definition starting at column 0: return type words, name, parameter list, "{".
_FUNCTION_DEF = re.compile(
    r"^(?P<head>(?:[A-Za-z_]\w*[ \t*]+)+?(?P<name>[A-Za-z_]\w*)[ \t]*\((?P<params>[^()]*)\))[ \t]*\n?[ \t]*\{",
    re.M,
)
# CasADi's helpers: "casadi_real casadi_fabs(casadi_real x) {" (renamed by macros per file).
_HELPER_DEF = re.compile(r"^(?!static )((?:const )?(?:casadi_real|casadi_int|void|int)\*? casadi_\w+\()", re.M)


def split_code(text: str) -> list[tuple[bool, str]]:
    """Split C text into ``(is_code, piece)``: comments and string/char literals are not code."""
    pieces: list[tuple[bool, str]] = []
    pos = 0
    for m in _NON_CODE.finditer(text):
        if m.start() > pos:
            pieces.append((True, text[pos:m.start()]))
        pieces.append((False, m.group(0)))
        pos = m.end()
    if pos < len(text):
        pieces.append((True, text[pos:]))
    return pieces


def map_code(text: str, transform) -> str:
    """Apply ``transform`` to the code pieces of ``text`` only."""
    return "".join(transform(piece) if is_code else piece for is_code, piece in split_code(text))


def rename_function(text: str, old: str, new: str) -> str:
    """Rename the exported symbols ``old``, ``old_work`` ... to ``new``, ``new_work`` ...

    Only whole identifiers that start with ``old`` are renamed (comments included, so the
    signature comment CasADi writes names the C symbol); internal symbols carry the file's own
    prefix (``vrs_module_step_f0``) and are left alone.
    """
    if old == new:
        return text
    return re.sub(r"(?<![A-Za-z0-9_])" + re.escape(old) + r"(?![A-Za-z0-9])", new, text)


def _body_end(text: str, open_brace: int) -> int:
    """Index just past the brace that closes the one at ``open_brace`` (code only)."""
    depth = 0
    i = open_brace
    n = len(text)
    while i < n:
        c = text[i]
        if c == "/" and text.startswith("/*", i):
            i = text.index("*/", i + 2) + 2
            continue
        if c == "/" and text.startswith("//", i):
            i = text.index("\n", i)
            continue
        if c in "\"'":
            j = i + 1
            while text[j] != c:
                j += 2 if text[j] == "\\" else 1
            i = j + 1
            continue
        if c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
            if depth == 0:
                return i + 1
        i += 1
    raise ValueError("postprocess: unbalanced braces in generated C")


def _parameter_names(params: str) -> list[str]:
    names = []
    for param in params.split(","):
        param = param.strip()
        if not param or param == "void":
            continue
        words = re.findall(r"[A-Za-z_]\w*", param)
        if words:
            names.append(words[-1])
    return names


_DECLARATION_LINE = re.compile(
    r"[ \t]*(?:const[ \t]+)?(?:casadi_real|casadi_int|int|float|double|char)\b[^;(){}]*;[ \t]*(?=\n)")


def _declarations_length(body: str) -> int:
    """Length of the leading run of declaration lines of a function body (starting after '{')."""
    pos = 0
    if not body.startswith("\n"):
        return 0
    while True:
        m = _DECLARATION_LINE.match(body, pos + 1)
        if m is None or body[pos] != "\n":
            return pos
        pos = m.end()


def silence_unused_parameters(text: str) -> str:
    """Add ``(void)name;`` at the top of each function body that never uses parameter ``name``.

    This is what ``-Wunused-parameter`` asks for, and keeps CasADi's uniform calling convention
    ``f(arg, res, iw, w, mem)`` (the wrapper and ``casadi.external`` rely on it).
    """
    out: list[str] = []
    pos = 0
    for m in _FUNCTION_DEF.finditer(text):
        if m.start() < pos:  # inside a body already handled (cannot happen at column 0, but be safe)
            continue
        open_brace = m.end() - 1
        end = _body_end(text, open_brace)
        body = text[open_brace + 1:end - 1]
        body_code = "".join(piece for is_code, piece in split_code(body) if is_code)
        unused = [p for p in _parameter_names(m.group("params"))
                  if not re.search(r"(?<![\w])" + re.escape(p) + r"(?![\w])", body_code)]
        # After the leading declarations, so no statement precedes a declaration (C90 style).
        insert_at = open_brace + 1 + _declarations_length(body)
        out.append(text[pos:insert_at])
        if unused:
            out.append("\n  " + " ".join(f"(void){p};" for p in unused))
        pos = insert_at
    out.append(text[pos:])
    return "".join(out)


def make_helpers_static(text: str) -> str:
    """Give CasADi's helper functions (``casadi_fabs``, ``casadi_sign`` ...) internal linkage."""
    return _HELPER_DEF.sub(r"static \1", text)


def typed_special_constants(text: str) -> str:
    """``casadi_nan`` / ``casadi_inf`` as ``casadi_real`` (C99's NAN and INFINITY are float: in a double
    build ``c ? x : NAN`` would promote them, which ``-Wdouble-promotion`` rejects)."""
    text = text.replace("#define casadi_nan NAN", "#define casadi_nan ((casadi_real)NAN)")
    return text.replace("#define casadi_inf INFINITY", "#define casadi_inf ((casadi_real)INFINITY)")


def _float_code(code: str) -> str:
    code = _MATH_CALL.sub(lambda m: m.group(1) + "f" + m.group(2), code)
    return _FLOAT_LITERAL.sub(lambda m: m.group(1) + "F", code)


def to_float_profile(text: str) -> str:
    """Float profile: ``sin(`` -> ``sinf(`` (every C99 math function) and ``1.`` -> ``1.F``.

    With ``casadi_real`` = float this leaves no double operation in the code: checked by
    compiling with ``-Wdouble-promotion -Werror`` and by the undefined symbols of the ARM objects.
    """
    return map_code(text, _float_code)


def double_literals(text: str) -> list[str]:
    """Floating literals without a suffix left in the code of ``text`` (empty after the float pass)."""
    found: list[str] = []
    for is_code, piece in split_code(text):
        if is_code:
            found += [m.group(1) for m in _FLOAT_LITERAL.finditer(piece)]
    return found


def double_math_calls(text: str) -> list[str]:
    """Calls of double math functions left in the code of ``text``."""
    found: list[str] = []
    for is_code, piece in split_code(text):
        if is_code:
            found += [m.group(1) for m in _MATH_CALL.finditer(piece)]
    return found


def add_include_guard(header: str, guard: str) -> str:
    """Wrap a header in ``#ifndef guard`` (CasADi's headers have none)."""
    return f"#ifndef {guard}\n#define {guard}\n\n{header.rstrip()}\n\n#endif /* {guard} */\n"


def comment_block(lines: list[str], style: str = "c") -> str:
    """Render lines as a leading comment: ``c`` (``/* */``), ``hash`` (``#``) or ``html``."""
    if style == "c":
        body = "\n".join((" * " + line).rstrip() for line in lines)
        return "/*\n" + body.replace("*/", "* /") + "\n */\n"
    if style == "hash":
        return "\n".join(("# " + line).rstrip() for line in lines) + "\n"
    if style == "html":
        return "<!--\n" + "\n".join(("  " + line).rstrip() for line in lines).replace("-->", "- ->") + "\n-->\n"
    raise ValueError(f"comment style: expected c, hash or html, got {style!r}")
