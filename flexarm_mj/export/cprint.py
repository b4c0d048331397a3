"""A C99 printer for CasADi SX functions: one ``static`` function, a stack work array, no heap.

:func:`print_function` walks the SX algorithm of a CasADi ``Function`` (``n_instructions``,
``instruction_id/input/output/constant``) and writes each instruction as one C statement on a
``double w[sz_w]`` work array local to the function. The result uses nothing but ``<math.h>``
(``sin``, ``floor``, ``fmin``, ...): no heap, no globals, no other symbol.

Why the package's printer and not CasADi's own code generation (``casadi.CodeGenerator``): the
exported controller must compile with ``cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic`` and
export only its own API. CasADi 3.8.2's generated file for a two-input SX function fails that
line (four ``-Wunused-parameter`` errors: ``iw``, ``w`` and ``mem`` of the evaluation function,
``mem`` of ``*_release``) and defines 17 external symbols besides the function (``*_checkout``,
``*_incref``, ``*_sparsity_in``, ``*_work``, its ``fmax`` helper, ...), with its memory protocol
(``arg``/``res``/``iw``/``w`` pointer arrays) in the caller's way. Silencing that would mean
patching generated text; printing the algorithm is shorter and leaves nothing to patch. The
statements are the VM's own operations in its own order, so a compiled function agrees with
CasADi's evaluation bit for bit (``tests/test_export.py``; C compiled with ``-ffp-contract=off``,
as the VM itself is: a fused multiply-add would round differently).

Constants are printed as C99 hexadecimal floating literals (``0x1.8p+1``), exact.
"""

from __future__ import annotations

import math

from flexarm_mj.errors import ParameterError

__all__ = ["print_function", "c_double", "c_float", "c_literal", "SUPPORTED", "REALS"]

#: The C types the printer writes the arithmetic in.
REALS = ("double", "float")


def c_double(v: float) -> str:
    """The exact C99 literal of a double (hexadecimal; ``INFINITY``/``NAN`` from ``<math.h>``)."""
    v = float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    s = v.hex()
    return f"({s})" if v < 0 else s


def c_float(v: float) -> str:
    """The C99 ``float`` literal of ``v`` rounded to single precision (hexadecimal, exact for that float)."""
    import numpy as np

    f = np.float32(v)
    if np.isnan(f) or np.isinf(f):
        return c_double(float(f))
    s = float(f).hex() + "f"
    return f"({s})" if f < 0 else s


def c_literal(v: float, real: str = "double") -> str:
    """:func:`c_double` or :func:`c_float` by ``real`` (one of :data:`REALS`)."""
    return c_float(v) if real == "float" else c_double(v)


_FLOAT_FUNCS = ("exp", "log", "sqrt", "sin", "cos", "tan", "asin", "acos", "atan", "floor", "ceil", "fabs",
                "sinh", "cosh", "tanh", "asinh", "acosh", "atanh", "erf", "log1p", "expm1", "pow", "fmin",
                "fmax", "fmod", "atan2", "copysign", "hypot")


def _for_real(fmt: str, real: str) -> str:
    """An operation's C text for ``real``: the ``f``-suffixed <math.h> functions and float constants."""
    if real == "double":
        return fmt
    import re

    out = re.sub(r"\b(" + "|".join(_FLOAT_FUNCS) + r")\(", lambda m: m.group(1) + "f(", fmt)
    out = out.replace("(double)", "(float)")
    return re.sub(r"\b(\d+\.\d+)\b", r"\1f", out)


def _ops():
    import casadi as ca

    un = {"NEG": "-{0}", "EXP": "exp({0})", "LOG": "log({0})", "SQRT": "sqrt({0})", "SQ": "{0}*{0}",
          "TWICE": "2.0*{0}", "SIN": "sin({0})", "COS": "cos({0})", "TAN": "tan({0})", "ASIN": "asin({0})",
          "ACOS": "acos({0})", "ATAN": "atan({0})", "FLOOR": "floor({0})", "CEIL": "ceil({0})",
          "FABS": "fabs({0})", "SIGN": "({0}<0 ? -1.0 : ({0}>0 ? 1.0 : {0}))", "NOT": "(double)(!{0})",
          "INV": "1.0/{0}", "SINH": "sinh({0})", "COSH": "cosh({0})", "TANH": "tanh({0})",
          "ASINH": "asinh({0})", "ACOSH": "acosh({0})", "ATANH": "atanh({0})", "ERF": "erf({0})",
          "LOG1P": "log1p({0})", "EXPM1": "expm1({0})", "ASSIGN": "{0}"}
    bi = {"ADD": "{0}+{1}", "SUB": "{0}-{1}", "MUL": "{0}*{1}", "DIV": "{0}/{1}", "POW": "pow({0},{1})",
          "CONSTPOW": "pow({0},{1})", "LT": "(double)({0}<{1})", "LE": "(double)({0}<={1})",
          "EQ": "(double)({0}=={1})", "NE": "(double)({0}!={1})", "AND": "(double)({0} && {1})",
          "OR": "(double)({0} || {1})", "IF_ELSE_ZERO": "({0}==0 ? 0.0 : {1})", "FMIN": "fmin({0},{1})",
          "FMAX": "fmax({0},{1})", "FMOD": "fmod({0},{1})", "ATAN2": "atan2({0},{1})",
          "COPYSIGN": "copysign({0},{1})", "HYPOT": "hypot({0},{1})"}
    table = {}
    for names, n in ((un, 1), (bi, 2)):
        for k, fmt in names.items():
            code = getattr(ca, "OP_" + k, None)
            if code is not None:
                table[code] = (k, n, fmt)
    return table


#: Names of the SX operations the printer writes (besides OP_INPUT, OP_OUTPUT, OP_CONST).
SUPPORTED = tuple(sorted(v[0] for v in _ops().values()))


def print_function(f, name: str, storage: str = "static", real: str = "double") -> str:
    """C99 source of the SX function ``f`` as ``storage void name(const real *i0, ..., real *o0, ...)``.

    Every input and output is a dense double array of its ``nnz`` (column-major, CasADi's order);
    an output must not alias an input (the algorithm reads some inputs after writing some outputs).

    Parameters
    ----------
    f : casadi.Function
        An SX function (``f.is_a("SXFunction")``).
    name : str
        The C identifier.
    storage : str
        ``"static"`` (the default: the function is private to its file) or ``""`` (external).
    real : {"double", "float"}
        The arithmetic: ``"float"`` prints single-precision constants, work array and ``<math.h>``
        functions (``sinf``, ``fminf``, ...) for targets without double precision; it no longer
        agrees bit for bit with CasADi (which evaluates in double).

    Raises
    ------
    ParameterError
        ``f`` is not an SX function, or holds an operation the printer does not write (named).
    """
    import casadi as ca

    if not f.is_a("SXFunction"):
        raise ParameterError(f"print_function needs a CasADi SX function, got {f.class_name()} {f.name()!r}")
    if real not in REALS:
        raise ParameterError(f"print_function: real must be one of {', '.join(REALS)}, got {real!r}")
    ops = _ops()
    nw = max(int(f.sz_w()), 1)
    args = [f"const {real} *i{j}" for j in range(f.n_in())] + [f"{real} *o{j}" for j in range(f.n_out())]
    lines = [f"{storage + ' ' if storage else ''}void {name}({', '.join(args) or 'void'})", "{",
             f"    {real} w[{nw}];"]
    used_in = set()
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op == ca.OP_INPUT:
            (o,), (j, nz) = f.instruction_output(k), f.instruction_input(k)
            used_in.add(j)
            lines.append(f"    w[{o}] = i{j}[{nz}];")
        elif op == ca.OP_OUTPUT:
            (a,), (j, nz) = f.instruction_input(k), f.instruction_output(k)
            lines.append(f"    o{j}[{nz}] = w[{a}];")
        elif op == ca.OP_CONST:
            (o,) = f.instruction_output(k)
            lines.append(f"    w[{o}] = {c_literal(f.instruction_constant(k), real)};")
        elif op in ops:
            opname, n, fmt = ops[op]
            ins = f.instruction_input(k)
            (o,) = f.instruction_output(k)
            expr = _for_real(fmt, real).format(*[f"w[{a}]" for a in ins[:n]])
            lines.append(f"    w[{o}] = {expr};")
        else:
            label = next((k2 for k2 in dir(ca) if k2.startswith("OP_") and getattr(ca, k2) == op), str(op))
            raise ParameterError(f"print_function: {f.name()!r} holds the operation {label}, which the C printer "
                                 f"does not write (it writes {', '.join(SUPPORTED)})")
    for j in range(f.n_in()):            # an input no output depends on: used, so -Wunused-parameter stays quiet
        if j not in used_in:
            lines.insert(3, f"    (void)i{j};")
    lines.append("}")
    return "\n".join(lines) + "\n"
