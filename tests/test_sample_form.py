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
