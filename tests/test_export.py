"""The exported C: the SX printer agrees with CasADi's evaluation bit for bit (random functions)."""

import ctypes

import numpy as np
import pytest

from flexarm_mj.errors import ParameterError
from flexarm_mj.export.cc import compile_shared, find_cc
from flexarm_mj.export.cprint import print_function

NEED_CC = pytest.mark.skipif(find_cc() is None, reason="no C compiler (cc, gcc, clang) on PATH: the C cannot be checked")

_UN = ("sin", "cos", "tanh", "exp", "sqrt", "floor", "fabs", "atan", "neg", "sq")
_BI = ("add", "sub", "mul", "div", "fmin", "fmax", "pow", "lt", "le", "if_else", "atan2", "eq")


def _random_function(ca, rng, n_in=3, n_ops=60):
    a, b = ca.SX.sym("a", n_in), ca.SX.sym("b", 2)
    pool = [a[i] for i in range(n_in)] + [b[0], b[1], ca.SX(float(rng.normal()))]
    for _ in range(n_ops):
        if rng.random() < 0.4:
            x = pool[rng.integers(len(pool))]
            u = _UN[rng.integers(len(_UN))]
            e = {"sqrt": lambda x: ca.sqrt(ca.fabs(x)), "exp": lambda x: ca.exp(ca.tanh(x)), "neg": lambda x: -x,
                 "sq": lambda x: x * x}.get(u, getattr(ca, u, None))(x)
        else:
            x, y = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
            o = _BI[rng.integers(len(_BI))]
            e = {"add": x + y, "sub": x - y, "mul": x * y, "div": x / (1.5 + y * y), "fmin": ca.fmin(x, y),
                 "fmax": ca.fmax(x, y), "pow": ca.power(ca.fabs(x) + 0.5, ca.tanh(y)), "lt": x < y, "le": x <= y,
                 "if_else": ca.if_else(x > 0, y, 2.0 * x), "atan2": ca.atan2(x, y), "eq": x == y}[o]
        pool.append(e)
    outs = ca.vertcat(*pool[-6:]), ca.vertcat(pool[-7], pool[-9])
    return ca.Function("rnd", [a, b], list(outs), {"cse": True})


@NEED_CC
def test_printed_functions_agree_with_casadi_bit_for_bit(tmp_path):
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(7)
    fs = [_random_function(ca, rng) for _ in range(8)]
    src = "#include <math.h>\n" + "".join(print_function(f, f"rnd{i}", storage="") for i, f in enumerate(fs))
    (tmp_path / "rnd.c").write_text(src)
    lib = ctypes.CDLL(str(compile_shared([tmp_path / "rnd.c"], tmp_path / "librnd.so")))
    P = ctypes.POINTER(ctypes.c_double)
    for i, f in enumerate(fs):
        c_f = getattr(lib, f"rnd{i}")
        for _ in range(20):
            a, b = rng.normal(size=3) * 3, rng.normal(size=2) * 3
            o0, o1 = np.empty(6), np.empty(2)
            c_f(a.ctypes.data_as(P), b.ctypes.data_as(P), o0.ctypes.data_as(P), o1.ctypes.data_as(P))
            r0, r1 = (np.asarray(v, float).ravel() for v in f(a, b))
            assert o0.tobytes() == r0.tobytes() and o1.tobytes() == r1.tobytes(), (i, o0 - r0, o1 - r1)


def test_unknown_operation_is_refused():
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    with pytest.raises(ParameterError, match="OP_ERFINV"):
        print_function(ca.Function("g", [x], [ca.erfinv(x)]), "g")
    with pytest.raises(ParameterError, match="SX function"):
        print_function(ca.Function("g", [ca.MX.sym("y")], [ca.MX.sym("y") * 0 + 1]), "g")
