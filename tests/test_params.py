"""Parameters: defaults, variants, overrides, TOML files and the clear error for each bad value."""

import math

import pytest

import flexarm_mj as fm
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams, load_params


def test_defaults_are_table1():
    p = fm.ArmParams()
    assert (p.M1, p.M2, p.L1, p.L2, p.g) == (1.0, 1.0, 0.8, 0.8, 9.8)
    assert (p.kt, p.ks, p.bs, p.ka, p.bv, p.J) == (0.8, 450.0, 510.0, 6.0, 0.02, 0.0002)


def test_frozen_and_replace():
    p = fm.ArmParams()
    with pytest.raises(Exception):
        p.M1 = 2.0
    q = p.replace(L2=0.05, M2=0.1)
    assert (q.L2, q.M2, p.L2) == (0.05, 0.1, 0.8)


def test_five_variants():
    assert len(fm.VARIANTS) == 5
    pairs = {(v["L2"], v["M2"]) for v in fm.VARIANTS.values()}
    assert pairs == {(0.05, 1.0), (0.10, 1.0), (0.10, 0.1), (0.10, 0.05), (0.05, 0.1)}
    assert fm.variant("L2_0.10_M2_0.05").M2 == 0.05


@pytest.mark.parametrize("name", ["M1", "M2", "L1", "L2", "J", "ks", "kt"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_nonpositive_rejected(name, value):
    with pytest.raises(ParameterError, match=f"'{name}'.*> 0"):
        fm.ArmParams().replace(**{name: value})


@pytest.mark.parametrize("name", ["bs", "ka", "bv"])
def test_negative_damping_rejected(name):
    with pytest.raises(ParameterError, match=f"'{name}'.*>= 0"):
        fm.ArmParams().replace(**{name: -0.1})
    assert getattr(fm.ArmParams().replace(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_non_finite_or_non_numeric_rejected(value):
    with pytest.raises(ParameterError, match="'M1'"):
        fm.ArmParams(M1=value)


def test_unknown_key_rejected():
    with pytest.raises(ParameterError, match="unknown parameter 'mass'"):
        fm.ArmParams().replace(mass=1.0)


def test_unknown_variant_rejected():
    with pytest.raises(ParameterError, match="unknown variant"):
        fm.variant("nope")


def test_toml_roundtrip(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('variant = "L2_0.05_M2_1"\n[params]\nks = 500.0\n')
    p = fm.load_params(f)
    assert (p.L2, p.M2, p.ks) == (0.05, 1.0, 500.0)
    g = tmp_path / "flat.toml"
    g.write_text("bs = 100\n")
    assert fm.ArmParams.from_toml(g).bs == 100.0


@pytest.mark.parametrize("text,match", [
    ("ks = -1\n", "'ks'"),
    ("ks = 'a'\n", "'ks'"),
    ("foo = 1\n", "unknown parameter 'foo'"),
    ("ks = \n", "not valid TOML"),
    ('variant = "x"\n', "unknown variant"),
])
def test_bad_toml(tmp_path, text, match):
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=match):
        fm.load_params(f)


def test_missing_toml(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        fm.load_params(tmp_path / "none.toml")


@pytest.mark.parametrize("text,match", [
    ("ks = 1" + "0" * 400 + "\n", "beyond the float range"),
    ("params = 3\n", "must be a table"),
    ("ks = 1e20\n", "plausible range"),
    ("ks = [1]\n", "got a list"),
    ("ks = {a = 1}\n", "got a table"),
    ("variant = 3\n", "must be a string"),
    ("ks = 400\n[params]\nks = 500\n", "both at top level"),
    ("a = " + "[" * 20000 + "]" * 20000 + "\n", "nested too deeply"),
])
def test_bad_toml_every_failure_names_the_file(tmp_path, text, match):
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=match) as exc:
        load_params(f)
    assert str(f) in str(exc.value)


def test_params_file_too_large_or_not_a_file(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# pad\n" * 20000)
    with pytest.raises(ParameterError, match="at most"):
        load_params(big)
    with pytest.raises(ParameterError, match="folder"):
        load_params(tmp_path)
    with pytest.raises(ParameterError, match="empty"):
        load_params("")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"ks = 450 # \xe9\n")
    with pytest.raises(ParameterError, match="UTF-8"):
        load_params(bad)


@pytest.mark.parametrize("changes,match", [
    (dict(L2=1e-300), "plausible range"), (dict(L2=1e308), "plausible range"), (dict(M2=1e-20), "plausible"),
    (dict(ks=1e20), "plausible"), (dict(L1=1e-9), "plausible"),
    (dict(M2=1e-4, L2=1e-3), "link-2 inertia"), (dict(ks=1e9, J=1e-8), "transmission frequency"),
])
def test_plausibility_bounds(changes, match):
    with pytest.raises(ParameterError, match=match):
        ArmParams(**changes)


def test_bounds_table_covers_every_parameter_and_holds_table1():
    from dataclasses import fields

    from flexarm_mj.model.params import BOUNDS

    assert set(BOUNDS) == {f.name for f in fields(ArmParams)}
    for name, value in ArmParams().as_dict().items():
        lo, hi, _ = BOUNDS[name]
        assert lo <= value <= hi


def test_coulomb_friction_fields_default_zero_nonnegative_and_from_toml(tmp_path):
    assert (fm.ArmParams().fc1, fm.ArmParams().fc2) == (0.0, 0.0)
    for name in ("fc1", "fc2"):
        with pytest.raises(ParameterError, match=f"'{name}'.*>= 0"):
            fm.ArmParams().replace(**{name: -0.1})
        with pytest.raises(ParameterError, match=f"'{name}'.*plausible range"):
            fm.ArmParams().replace(**{name: 1e5})
    f = tmp_path / "fc.toml"
    f.write_text('variant = "L2_0.05_M2_1"\nfc1 = 0.4\nfc2 = 0.15\n')
    p = load_params(f)
    assert (p.fc1, p.fc2, p.L2) == (0.4, 0.15, 0.05)
    f.write_text('fc2 = "0.1"\n')
    with pytest.raises(ParameterError, match="'fc2'"):
        load_params(f)
