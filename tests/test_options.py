"""Options are checked where they apply: every (engine, method) path declares its options, and every
option that a path does not use is refused — by :func:`flexarm_mj.simulate` and by the CLI —
before any physics, with one line naming the option and the path."""

import pytest

import flexarm_mj as fm
from flexarm_mj import engines
from flexarm_mj.model.cases import get_case
from flexarm_mj.model.dynamics import CORRECTED

# a value each option's check accepts (the refusal comes before the check; the acceptance test needs it)
VALUES = {"rtol": 1e-6, "atol": 1e-6, "dt_out": 1e-3, "progress": None, "max_nfev": 10 ** 6, "dt": 5e-4,
          "integrator": "implicitfast", "step_tol": 1e-2, "substeps": 1, "scheme": "ros2", "jac_every": 10,
          "arm": None, "loop": "auto"}


@pytest.fixture(scope="module")
def laws():
    case = get_case("case2")
    p = case.default_params()
    return case, {"continuous": fm.make_controller("pd", p),
                  "sampled": fm.make_controller("lab", p, reference=case.reference, start_pose=(0.0,) * 4)}


def _paths():
    """Every (engine, method) pair the declarations allow, and every option name of any path."""
    names = set()
    pairs = []
    for e in engines.ENGINES:
        for m in engines.METHODS:
            st = engines.stepper(m)
            if st.NEEDS in engines.plant_class(e).CAPABILITIES:
                pairs.append((e, m))
                names |= set(engines.options_of(e, m))
    return pairs, sorted(names)


def test_values_cover_every_declared_option():
    _, names = _paths()
    assert set(names) == set(VALUES), set(names) ^ set(VALUES)


def test_every_path_refuses_every_option_it_does_not_use_and_takes_those_it_does(laws):
    case, law = laws
    pairs, names = _paths()
    assert len(pairs) >= 14 and len(names) >= 10
    refused = 0
    for engine, method in pairs:
        lw = law["sampled" if engines.stepper(method).SAMPLED else "continuous"]
        declared = engines.options_of(engine, method)
        path = engines.plan(engine, lw, case, CORRECTED, {"method": method, **{k: VALUES[k] for k in declared}})
        assert path.stepper.NAME == method                       # every declared option is taken
        for name in names:
            if name in declared:
                continue
            with pytest.raises(fm.ParameterError) as exc:
                engines.plan(engine, lw, case, CORRECTED, {"method": method, name: VALUES[name]})
            msg = str(exc.value)
            assert "\n" not in msg and f"'{name}'" in msg and f"'{engine}'" in msg and f"'{method}'" in msg, msg
            refused += 1
    assert refused >= 60, refused


def test_the_reported_cases_are_refused():
    """The options once swallowed without a word."""
    cases = [
        (("case1", "lab"), dict(rtol=1e-3, atol=1.0, method="RK45", solver="radau", duration=0.1)),
        (("case1", "lab"), dict(rtol=1e-3, duration=0.1)),
        (("case1", "pd"), dict(engine="mujoco", dt=1e-3, duration=0.1)),
        (("case1", "pd"), dict(max_nfev=1000, duration=0.1)),                 # analytic CVODES has no evaluation cap
        (("case1", "pd"), dict(method="radau", integrator="euler", duration=0.1)),
        (("case1", "pd"), dict(scheme="expo", duration=0.1)),
        (("case1", "pd"), dict(method="sampled", duration=0.1)),
        (("case1", "pd"), dict(method="mj_step", duration=0.1)),           # analytic has no mj_step
        (("case1", "pd"), dict(solver="radau", duration=0.1)),             # the old name, not an alias
    ]
    for (case, ctrl), kw in cases:
        with pytest.raises(fm.ParameterError) as exc:
            fm.simulate(case, ctrl, **kw)
        assert "\n" not in str(exc.value)


def test_one_meaning_per_name_on_both_engines():
    """``method`` names the stepper on both engines; MuJoCo's own integrator is ``integrator``."""
    for e in engines.ENGINES:
        for m in engines.METHODS:
            assert "solver" not in engines.options_of(e, m)
            assert "method" not in engines.options_of(e, m)        # the path's name, not one of its options
    a = fm.simulate("case1", "pd", duration=0.05, method="radau")
    m = fm.simulate("case1", "pd", engine="mujoco", duration=0.05, method="radau")
    assert a.info["method"] == m.info["method"] == "radau" and a.info["solver"] == "scipy Radau"
    assert "scipy Radau" in m.info["solver"]


def test_each_default_is_owned_once():
    """dt_out and progress are one Option object on every path; mj_step's default dt is the scene's."""
    from flexarm_mj.model import mjcf
    from flexarm_mj.engines import base

    pairs, _ = _paths()
    for e, m in pairs:
        o = engines.options_of(e, m)
        assert o["dt_out"] is base.DT_OUT and o["progress"] is base.PROGRESS
    assert engines.options_of("mujoco", "mj_step")["dt"].default == mjcf.TIMESTEP


@pytest.mark.parametrize("argv, words", [
    (["case1", "--controller", "pd", "--engine", "mujoco", "--dt", "1e-3"], ["--dt", "cvodes"]),
    (["case1", "--controller", "pd", "--engine", "analytic", "--method", "mj_step"], ["mj_step", "analytic"]),
    (["case2", "--controller", "lab", "--engine", "analytic", "--method", "cvodes"], ["sampled"]),
    (["case2", "--controller", "pd", "--engine", "mujoco", "--loop", "c"], ["'loop'", "cvodes"]),
])
def test_cli_refuses_a_flag_where_it_does_not_apply(argv, words, tmp_path, capsys):
    """The command line's own entry point, in this process (``tests/test_cli.py`` runs it as a subprocess)."""
    from flexarm_mj.cli.run import main

    out = tmp_path / "out"
    code = main([*argv, "--duration", "0.1", "--out", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("flexarm_mj.run: error:"), lines
    assert all(w in lines[0] for w in words), lines[0]
    assert not out.exists()


@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_a_bad_value_is_refused_before_the_lab_design(engine, monkeypatch):
    """A value its declaration refuses (``loop="fast"``) is an error at once, not after the lab
    law's design search (seconds): simulate checks the values before building the law."""
    import flexarm_mj.api as api

    def no_design(*a, **k):
        raise AssertionError("the law was built before the option's value was checked")

    monkeypatch.setattr(api, "make_controller", no_design)
    with pytest.raises(fm.ParameterError, match="option 'loop' must be one of"):
        fm.simulate("case2", "lab", engine=engine, loop="fast")
