"""The CLI's promise as a property (hypothesis): whatever the parameters, numbers and TOML text,
the exit code is 0, 1 or 2; a failure is at most one line on stderr with no traceback; and the
output folder holds files only if the run succeeded."""

import math
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexarm_mj.cli import run
from flexarm_mj.model.params import BOUNDS

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e-320, max_value=1e308),
    st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
    st.sampled_from(["abc", "", "1e", "0x10", "-0", "1_000"]),
)
FIELDS = st.sampled_from(sorted(BOUNDS) + ["variant", "bogus", "params"])


def toml_value(v):
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    return str(v)


def check_promise(capsys, args, out):
    code = run.main(args + ["--out", str(out), "--quiet", "--engine", "analytic", "--controller", "pd"])
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (args, code, err)
    assert "Traceback" not in err, err
    if code:
        assert len(err.strip().splitlines()) <= 1, err
        assert not out.exists() or not any(out.iterdir()), (args, list(out.iterdir()))
    return code


SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(case=st.sampled_from(["case1", "case2", "case3", "case9"]),
       l2=st.one_of(st.none(), NUMBERS), m2=st.one_of(st.none(), NUMBERS),
       duration=st.one_of(st.floats(min_value=1e-6, max_value=0.5), NUMBERS))
def test_cli_numbers_keep_the_promise(capsys, case, l2, m2, duration):
    args = [case, "--duration", str(duration)]
    for flag, v in (("--L2", l2), ("--M2", m2)):
        if v is not None:
            args += [flag, str(v)]
    with tempfile.TemporaryDirectory() as d:
        check_promise(capsys, args, Path(d) / "out")


@SETTINGS
@given(entries=st.lists(st.tuples(FIELDS, NUMBERS), max_size=4), junk=st.text(max_size=30))
def test_toml_inputs_keep_the_promise(capsys, entries, junk):
    with tempfile.TemporaryDirectory() as d:
        pf = Path(d) / "p.toml"
        text = "".join(f"{k} = {toml_value(v)}\n" for k, v in entries) + (junk if len(entries) % 2 else "")
        pf.write_text(text, encoding="utf-8")
        check_promise(capsys, ["case1", "--duration", "0.05", "--params", str(pf)], Path(d) / "out")
