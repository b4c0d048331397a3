"""The sampled law's one-sample contract (:class:`flexarm_mj.control.digital.SampleForm`): a law that
is not the lab law gets the compiled loop and the exported C by giving its formula, and the compiled
loop knows nothing else of it (issue 29 item 2)."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control.digital import DigitalLoop, SampleForm
from flexarm_mj.engines.compiled_loop import compiled_unsupported, constants, structure
from flexarm_mj.names import POS

Q = 2 * math.pi / 2 ** 18                 # one count of the default encoders [rad]
POSE = np.full(8, 0.05) * [1, 0, 1, 0, 1, 0, 1, 0]    # θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2
# motor currents from the motor-angle errors and rates (a PD on the motors, not tuned; its voltage
# stays inside V_max: the exported C limits with its estimate of ω, the drive with the true one)
K = np.zeros((2, 8))
K[0, 4], K[0, 5], K[1, 6], K[1, 7] = 20.0, 1.0, 10.0, 0.5


class _Fixed:
    """A constant reference: the pose, at rest."""

    def value(self, t):
        return POSE.copy()

    def values(self, t):
        return np.tile(POSE, (np.size(t), 1))


class _Law:
    name = "hold_pose"


def _hold(form, k, xs, uff, xhat, z, ns):
    return uff + ns.mtimes(ns.reshape(k["K"], 2, 8), xs - xhat), z


@dataclass
class HoldPose(DigitalLoop):
    """A user's sampled law: i = K (x* − x̂) toward a fixed pose, with its one-sample form."""

    gain: np.ndarray = None

    def initial_state(self):
        return np.zeros(0)

    def command(self, k, t, xhat, run):
        return self.gain @ (POSE - xhat)

    def sample_inputs(self, k0, n):
        return np.tile(POSE, (n, 1)), np.zeros((n, 2))

    def sample_form(self):
        return SampleForm("hold_pose", 0, (("K", 16),), _hold, {"K": self.gain})


def _law(gain=K):
    return HoldPose(_Law(), _Fixed(), gain=np.array(gain, float))


def test_a_users_sampled_law_runs_compiled_as_its_python_loop():
    law = _law()
    assert compiled_unsupported(law) == ""
    a = fm.simulate("case1", _law(), duration=0.3, loop="python")
    b = fm.simulate("case1", _law(), duration=0.3, loop="compiled")
    assert a.info["loop"] == "python" and b.info["loop"] == "compiled"
    np.testing.assert_array_equal(a.t, b.t)
    assert np.abs(a.x[:, POS] - b.x[:, POS]).max() <= Q
    np.testing.assert_allclose(b.current, a.current, rtol=0, atol=1e-9)
    assert np.abs(b.current).max() > 0.1          # the law did act
    c = fm.simulate("case1", _law(), duration=0.3, loop="c")      # the same form exported as C
    assert c.info["loop"] == "c"
    np.testing.assert_array_equal(c.x, b.x)
    np.testing.assert_array_equal(c.current, b.current)


def test_the_form_is_the_cache_key_and_its_numbers_are_inputs():
    a, b = _law(), _law(2 * K)
    sa, sb = structure(a, 1), structure(b, 1)
    assert sa == sb and hash(sa) == hash(sb)          # a new gain is no new function
    assert not np.array_equal(constants(sa, a, fm.ArmParams(), a.period), constants(sb, b, fm.ArmParams(), b.period))


def test_a_wrong_gain_length_or_a_law_without_form_says_why():
    with pytest.raises(fm.ParameterError, match="'K' has 8 values, declared 16"):
        SampleForm("x", 0, (("K", 16),), _hold, {"K": np.zeros(8)}).vectors()
    with pytest.raises(fm.ParameterError, match="no value for its gain 'K'"):
        SampleForm("x", 0, (("K", 16),), _hold, {}).vectors()
    plain = DigitalLoop(_Law(), _Fixed())
    assert "no one-sample form" in compiled_unsupported(plain)
    with pytest.raises(fm.SimulationError, match="no one-sample form"):
        structure(plain, 1)


def _sample_values(st, law, seed=0):
    """One sample's outputs (:func:`sample_terms`) at random state and inputs, and its instruction count."""
    import casadi as ca

    from flexarm_mj.engines.compiled_loop import N_IN, sample_terms

    x, acc, w = ca.SX.sym("x", 8), ca.SX.sym("a", st.n_acc), ca.SX.sym("w", N_IN)
    c = ca.SX.sym("c", sum(st.consts().values()))
    f = ca.Function("s", [x, acc, w, c], list(sample_terms(st, x, acc, w, c, ca)))
    rng = np.random.default_rng(seed)
    out = f(rng.normal(size=8) * 0.1, rng.normal(size=st.n_acc) * 0.1, rng.normal(size=N_IN) * 0.1,
            constants(st, law, fm.ArmParams(), law.period))
    return [np.asarray(o, float) for o in out], f.n_instructions()


def test_the_gains_exact_zeros_are_left_out_and_change_no_bit():
    law = _law()
    dense, sparse = structure(law, 1), structure(law, 1, sparse=True)
    assert dense.zeros == () and sparse.zeros == (("K", tuple(int(i) for i in np.flatnonzero(K.T.ravel() == 0))),)
    (a, na), (b, nb) = _sample_values(dense, law), _sample_values(sparse, law)
    assert nb < na                                                    # fewer operations …
    for u, v in zip(a, b):
        np.testing.assert_array_equal(u, v)                           # … the same bits
    other = K.copy()
    other[0, 0] = 1.0
    assert structure(_law(other), 1, sparse=True) != sparse           # another pattern: another function
