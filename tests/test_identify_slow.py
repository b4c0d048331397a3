"""Identification on simulated experiments whose truth the test draws (slow: minutes).

Plant: MuJoCo (engine differences count), case 2's default arm (L2 = 0.05 m) with ks, bs, ka, bv,
M2 each off by a uniform factor in ±20 %; the lab controller designed on the nominal arm; 5 s logs
(10 windows of 0.5 s: short enough for 20 trials, long enough to pin ks, bs, ka, M2 to ~1e-4).
Logs are generated once per session into a temporary folder.
"""

import math

import numpy as np
import pytest

import flexarm_mj as fm

pytestmark = pytest.mark.slow

FREE = ("ks", "bs", "ka", "bv", "M2")
PINNED = ("ks", "bs", "ka", "M2")
NOMINAL = fm.variant("L2_0.05_M2_1")
N_TRIALS = 20
LOG_S = 5.0


def draw(rng, base=NOMINAL, spread=0.2):
    f = rng.uniform(-spread, spread, len(FREE))
    return base.replace(**{k: getattr(base, k) * (1 + x) for k, x in zip(FREE, f)})


def _trials(folder, noise):
    rng = np.random.default_rng(2024)
    out = []
    for i in range(N_TRIALS):
        truth = draw(rng)
        path = folder / f"trial{i}_noise{noise:g}.npz"
        if not path.exists():
            r = fm.simulate("case2", "lab", engine="mujoco", params=truth, duration=LOG_S, noise=noise, seed=100 + i,
                            design_params=NOMINAL)
            fm.write_log(r, path)
        out.append((truth, fm.identify(path, FREE, NOMINAL)))
    return out


@pytest.fixture(scope="session")
def logs_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("ident_logs")


@pytest.fixture(scope="session")
def trials_noise1(logs_dir):
    return _trials(logs_dir, 1.0)


@pytest.fixture(scope="session")
def trials_quantisation_only(logs_dir):
    return _trials(logs_dir, 0.0)


def _coverage(trials, k):
    return sum(res.ci95[k][0] <= getattr(truth, k) <= res.ci95[k][1] for truth, res in trials)


def test_ks_bs_ka_m2_recovered_within_1_percent_and_intervals_cover(trials_noise1):
    for truth, res in trials_noise1:
        assert res.converged
        for k in PINNED:
            assert abs(res.values[k] / getattr(truth, k) - 1) < 0.01, (k, res.values[k], getattr(truth, k))
            assert res.identifiable[k], res.reasons[k]
    for k in PINNED:
        assert _coverage(trials_noise1, k) >= math.ceil(0.9 * N_TRIALS), (k, _coverage(trials_noise1, k))


def test_intervals_honest_with_quantisation_alone(trials_quantisation_only):
    """σ = 0: the residuals of a still encoder are a pattern, not white noise; the robust intervals still cover."""
    for k in PINNED:
        assert _coverage(trials_quantisation_only, k) >= math.ceil(0.9 * N_TRIALS), \
            (k, _coverage(trials_quantisation_only, k))
    s2 = [res.noise_variance_counts2 for _, res in trials_quantisation_only]
    assert max(s2) < 0.2            # quantisation alone: 1/12 count² (plus the engines' difference)


def test_J_flagged_not_identifiable_on_a_case1_log(tmp_path):
    base = fm.ArmParams()
    truth = base.replace(ks=base.ks * 1.1, bs=base.bs * 0.9, J=base.J * 1.2)
    # the static lab law (the log this test's figures were measured on)
    r = fm.simulate("case1", "lab", engine="mujoco", params=truth, duration=LOG_S, noise=1.0, seed=5, design_params=base,
                    structure="static")
    res = fm.identify(fm.write_log(r, tmp_path / "case1.npz"), ("ks", "bs", "ka", "J"), base)
    assert not res.identifiable["J"] and res.reasons["J"]
    # J drifts to its bound (the cost still falls as J → 0: 150 iterations reach J/J_true = 4e-4), so
    # the fit does not converge and, as any fit that is not a minimum, marks nothing identifiable
    assert not res.converged and not res.adequate and not any(res.identifiable.values())
    assert "J" in res.report() and "**no**" in res.report()
    assert res.report().startswith("**The model does not explain the log:** the fit did not converge")


def test_redesign_on_identified_parameters_within_2x_of_the_known_plant():
    # imported here: closed_loop loads the lab design (scipy.signal), ~0.7 s of every collection
    from flexarm_mj.ident.closed_loop import compare_designs

    truth = draw(np.random.default_rng(7))
    cmp = compare_designs(truth, "case2", "mujoco", FREE, seed=7)
    ratio = cmp.ratio("identified")
    assert max(ratio.values()) <= 2.0, (cmp.errors, ratio)
    assert max(cmp.ratio("nominal").values()) > max(ratio.values())     # the nominal design is worse



def test_one_scale_flagged_when_every_torque_parameter_is_free(tmp_path):
    """kt, both masses, the transmission, the frictions and J free: every torque scales together
    (g, L1, L2 fixed): a null direction of the Fisher matrix, reported with its members. (kt with
    the masses alone is pinned: the fixed J is 8 % of link 2's inertia on case 2.)"""
    truth = draw(np.random.default_rng(8))
    r = fm.simulate("case2", "lab", engine="mujoco", params=truth, duration=LOG_S, noise=1.0, seed=8,
                    design_params=NOMINAL)
    free = ("ks", "bs", "ka", "bv", "J", "kt", "M1", "M2")
    res = fm.identify(fm.write_log(r, tmp_path / "scale.npz"), free, NOMINAL)
    assert not any(res.identifiable.values()), res.reasons
    assert "near-null direction" in res.reasons["kt"] and "M2" in res.reasons["kt"]
