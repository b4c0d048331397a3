"""A law's options are declared once (``Entry.options``, each an :class:`Option`) and the command
line's flags come from the declarations: every declared option has a generated flag, a
hand-written one (:data:`flexarm_mj.cli.flags.HANDWRITTEN`) or cannot be written as text; the
flags the command line had keep their spellings; the registry loads no law's code."""

from __future__ import annotations

import subprocess
import sys

import pytest

from flexarm_mj.cli.flags import HANDWRITTEN
from flexarm_mj.control import REGISTRY, Entry, Option
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.options import one_of, positive_float

#: The flags of ``python -m flexarm_mj.run`` before the law flags were generated: a public promise.
RUN_FLAGS = ("--L2", "--M2", "--controller", "--current-limit", "--debug", "--delay", "--dt", "--duration",
             "--encoder-counts", "--engine", "--help", "--i-max", "--ideal-current-loop", "--method", "--model",
             "--noise", "--out", "--params", "--quiet", "--rate", "--render", "--rerun", "--rerun-spawn", "--seed",
             "--start-time", "--structure", "--v-max", "--variant", "--velocity-cutoff", "--voltage-profile", "-h")
#: Hand-written flags added beside the generated ones (the exported C in the loop, a design made elsewhere).
ADDED_FLAGS = ("--loop", "--design-params")


def _flags(ap) -> dict:
    return {s: a for a in ap._actions for s in a.option_strings}


def test_every_declared_law_option_has_its_flag_and_the_old_flags_stay():
    from flexarm_mj.cli.run import build_parser

    flags = _flags(build_parser())
    assert set(RUN_FLAGS) <= set(flags)
    for name, entry in REGISTRY.items():
        for key, opt in entry.options.items():
            flag = "--" + key.replace("_", "-")
            if key in HANDWRITTEN or not opt.takes_text():
                continue
            assert flag in flags, (name, key)
            assert opt.doc in flags[flag].help and repr(opt.default) in flags[flag].help
    assert set(ADDED_FLAGS) <= set(flags)
    generated = {f for f in flags if f not in RUN_FLAGS + ADDED_FLAGS}
    assert generated == {"--feedforward", "--integral-sign", "--margin"}


def test_a_generated_flag_is_checked_by_its_declaration():
    from flexarm_mj.cli.run import build_parser
    from flexarm_mj.errors import CliError

    ap = build_parser()
    args = ap.parse_args(["case1", "--controller", "pid_ff", "--integral-sign", "-"])
    assert args.law_integral_sign == "-"
    with pytest.raises(CliError, match="--integral-sign: option 'integral_sign' must be one of"):
        ap.parse_args(["case1", "--integral-sign", "x"])        # one line, exit 2 (cli.boundary)


def test_option_from_text_by_the_defaults_type():
    assert Option(1.0, positive_float).from_text("s", "2.5") == 2.5
    assert Option(3, lambda n, v: v).from_text("n", "4") == 4
    assert Option("a", one_of("a", "b")).from_text("k", "B") == "b"
    assert Option(False, lambda n, v: v).from_text("on", "true") is True
    assert not Option(None, lambda n, v: v).takes_text()
    assert Option(None, lambda n, v: v, parse=float).from_text("x", "1") == 1.0
    with pytest.raises(ParameterError, match="'s' must be a float"):
        Option(1.0, positive_float).from_text("s", "abc")
    with pytest.raises(ParameterError, match="'s'"):
        Option(1.0, positive_float).from_text("s", "-1")


def test_an_entry_declares_its_options_as_options():
    with pytest.raises(ParameterError, match="dict of name → Option"):
        Entry("x", lambda *a: None, ("case1",), ("corrected",), options=("scale",))


def test_the_defaults_are_the_declarations(monkeypatch):
    """make_controller passes every declared option to the factory: the given one checked, the
    others at their declared default."""
    import flexarm_mj as fm

    seen = {}
    entry = REGISTRY["pid_ff"]
    monkeypatch.setitem(REGISTRY, "pid_ff", Entry(entry.name, lambda *a, **o: seen.update(o) or entry.factory(*a, **o),
                                                 entry.cases, entry.models, entry.options, paper=True))
    fm.make_controller("pid_ff", feedforward="EQ14")
    assert seen == {"feedforward": "eq14", "integral_sign": "auto"}
    with pytest.raises(ParameterError, match="integral_sign"):
        fm.make_controller("pid_ff", integral_sign="*")


def test_the_parser_loads_no_law_code():
    code = ("import sys; from flexarm_mj.cli.run import build_parser; build_parser(); "
            "print(sorted(m for m in ('scipy', 'casadi', 'mujoco', 'matplotlib', 'control', 'flexarm_mj.control.lab',"
            " 'flexarm_mj.control.linear') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout
