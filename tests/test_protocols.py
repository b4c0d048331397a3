"""Plant capabilities are declared protocols (``flexarm_mj.engines.base``): a plant that declares a
capability has every member of its protocol, and a stepper uses no member of a plant beyond its
protocol and the :class:`Plant` base (checked by running the steppers on a plant that exposes
nothing else). ``method=`` takes a stepper class."""

from __future__ import annotations

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj import engines
from flexarm_mj.engines import base
from flexarm_mj.engines.base import (DT_OUT, PROGRESS, PROTOCOLS, Plant, Stepper, Trajectory, check_trajectory,
                                     output_grid)
from flexarm_mj.model.cases import get_case
from flexarm_mj.model.dynamics import CORRECTED

PLANT_MEMBERS = ("NAME", "MODELS", "OPTIONS", "CAPABILITIES", "params", "model", "offers", "info", "messages",
                 "check_warnings", "reset")


class Restricted:
    """A plant seen through one protocol: any other member is an AttributeError."""

    def __init__(self, plant, capability):
        self._plant = plant
        self._allowed = set(PLANT_MEMBERS) | set(base.protocol_members(PROTOCOLS[capability]))

    def __getattr__(self, name):
        if name not in self._allowed:
            raise AttributeError(f"the stepper used {name!r}, which its protocol does not declare")
        return getattr(self._plant, name)


def test_every_capability_of_every_plant_is_a_protocol_it_fulfils():
    for e in engines.ENGINES:
        cls = engines.plant_class(e)
        for cap in cls.CAPABILITIES:
            for m in base.protocol_members(PROTOCOLS[cap]):
                assert hasattr(cls, m) or m in cls.__annotations__, (e, cap, m)
    assert base.protocol_members(base.SymbolicPlant)[:6] == ("SYM", "RATE_SCALE", "SHORT_CIRCUIT", "CVODES_TOL",
                                                             "CVODES_BUDGET", "CVODES_SOLVER")


def test_a_plant_missing_a_member_of_its_capability_is_refused_at_definition():
    with pytest.raises(TypeError, match="offers 'held' without .*held_stepper"):
        class Bad(Plant):                              # noqa: F841
            CAPABILITIES = ("held",)
            HELD_OPTIONS: dict = {}

            def compiled_unsupported(self, law, sch, options):
                return ""

            def compiled_run(self, law, sch, x0, options):
                return None, {}

    with pytest.raises(TypeError, match="unknown capability"):
        class Worse(Plant):                            # noqa: F841
            CAPABILITIES = ("teleport",)


def test_a_stepper_entry_declares_the_capability_its_stepper_needs():
    for m, entry in engines.STEPPERS.items():
        assert entry().NEEDS == entry.needs, m
    with pytest.raises(TypeError, match="its STEPPERS entry says 'ivp'"):
        engines.StepperEntry("ivp", engines.STEPPERS["cvodes"].load)()


@pytest.mark.parametrize("engine, method", [("analytic", "cvodes"), ("analytic", "radau"), ("mujoco", "cvodes"),
                                            ("mujoco", "radau")])
def test_a_stepper_uses_only_its_protocol(engine, method):
    case = get_case("case1")
    law = fm.make_controller("pd", case.default_params(), reference=case.reference)
    path = engines.plan(engine, law, case, CORRECTED, {"method": method})
    plant = path.plant_class(case.default_params(), CORRECTED, **path.plant_options)
    full = path.stepper.run(plant, case, law, 0.2, **path.options)
    plant.reset()
    seen = path.stepper.run(Restricted(plant, path.stepper.NEEDS), case, law, 0.2, **path.options)
    assert np.array_equal(full.X, seen.X)


def test_the_restriction_can_fail():
    plant = engines.plant_class("analytic")(get_case("case1").default_params(), CORRECTED)
    with pytest.raises(AttributeError, match="does not declare"):
        Restricted(plant, "ivp").held_stepper          # noqa: B018


class LinearlyImplicitEuler(Stepper):
    """A stepper written outside the table: the linearly implicit Euler step
    y⁺ = y + h (I − hJ)⁻¹ f(y) at a fixed step (L-stable, first order) on any ``ivp`` plant."""

    NAME = "linearly_implicit_euler"
    NEEDS = "ivp"
    OPTIONS = {"dt_out": DT_OUT, "progress": PROGRESS}

    def run(self, plant, case, law, duration, *, dt_out=DT_OUT.default, progress=None) -> Trajectory:
        y, rhs, jac, x_of = plant.ivp_system(case, law)
        t = output_grid(duration, dt_out)
        n = 10                                         # steps per output interval
        Y = [y]
        for k in range(t.size - 1):
            h = (t[k + 1] - t[k]) / n
            for j in range(n):
                tj = t[k] + j * h
                y = y + h * np.linalg.solve(np.eye(y.size) - h * jac(tj, y), rhs(tj, y))
            Y.append(y)
        Y = np.array(Y)
        check_trajectory(t, x_of(Y), plant.NAME)
        return Trajectory(t, x_of(Y), Y[:, 8:], {"solver": "linearly implicit Euler"})


def test_method_takes_a_stepper_class_and_refuses_other_objects():
    r = fm.simulate("case1", "pd", duration=0.05, method=LinearlyImplicitEuler)
    ref = fm.simulate("case1", "pd", duration=0.05, method="radau")
    assert r.info["method"] == "linearly_implicit_euler"
    # first order at h = 1e-4 s over the start-up transient (the links swing ~1 rad in 2 ms): 3e-2 rad
    assert 1e-4 < np.max(np.abs(r.x[:, [0, 2]] - ref.x[:, [0, 2]])) < 5e-2
    assert fm.simulate("case1", "pd", duration=0.05, method=engines.stepper("cvodes").__class__).info["method"] == "cvodes"
    with pytest.raises(fm.ParameterError, match="option 'method'"):
        fm.simulate("case1", "pd", duration=0.05, method=object)
    with pytest.raises(fm.ParameterError, match="'rtol'.*linearly_implicit_euler"):
        fm.simulate("case1", "pd", duration=0.05, method=LinearlyImplicitEuler, rtol=1e-6)


@pytest.mark.parametrize("loop", ["python", "compiled"])
def test_the_sampled_stepper_uses_only_the_held_protocol(loop):
    case = get_case("case1")
    p = case.default_params()
    law = fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(case.x0[0::2]))
    path = engines.plan("analytic", law, case, CORRECTED, {"loop": loop})
    plant = path.plant_class(p, CORRECTED, **path.plant_options)
    full = path.stepper.run(plant, case, law, 0.1, **path.options)
    seen = path.stepper.run(Restricted(plant, "held"), case, law, 0.1, **path.options)
    assert seen.info["loop"] == full.info["loop"] and (loop == "python") == (full.info["loop"] == "python")
    assert np.array_equal(full.X, seen.X) and np.array_equal(full.current, seen.current)


def test_the_mj_step_stepper_uses_only_its_protocol():
    case = get_case("case1")
    law = fm.make_controller("pd", case.default_params(), reference=case.reference)
    path = engines.plan("mujoco", law, case, CORRECTED, {"method": "mj_step"})
    plant = path.plant_class(case.default_params(), CORRECTED, **path.plant_options)
    full = path.stepper.run(plant, case, law, 0.005, **path.options)
    plant.reset()
    seen = path.stepper.run(Restricted(plant, "mj_step"), case, law, 0.005, **path.options)
    assert np.array_equal(full.X, seen.X)
