"""The reports' verdict logic on small hand-made rows (no simulation): the lab report's and the
Sommerfeld report's derived numbers, and the template helpers."""

from types import SimpleNamespace

import numpy as np
import pytest

from flexarm_mj.studies import lab_report as LR
from flexarm_mj.studies import sommerfeld_report as SR
from flexarm_mj.analysis.report import fmt, word


def test_word_and_fmt():
    assert word(True, "meets", "does NOT meet") == "meets" and word(0, "a", "b") == "b"
    assert fmt(None) == "—" and fmt(float("nan")) == "—" and fmt(float("inf"), ".2f") == "—"
    assert fmt((1.25, 2.5), ".3g") == "1.25–2.5" and fmt(0.012345) == "0.0123" and fmt(3, ".2f") == "3.00"


def _comp_row(case, var, ctrl, eng, e_window, e_max, peak_i=(1.0, 2.0), wall=0.5, x=None):
    r = {"case": case, "variant": var, "controller": ctrl, "engine": eng, "e_window": list(e_window),
         "e_max": list(e_max), "peak_i": list(peak_i), "peak_V": [10.0, 12.0], "wall_s": wall, "load": 1.5,
         "x": np.zeros((3, 8)) if x is None else x}
    if ctrl == "lab":
        r["v_end_max"] = [11.0, 50.0 if (case, eng) == ("case2", "mujoco") else 9.0]
    return r


def _lag_row(case, key, eng, step, vel, pos, peak_i=(5.0, 5.0), v_end=(10.0, 10.0), dv=1.0):
    static = key != "default"
    return {"case": case, "key": key, "structure": "static" if static else "integral", "delay": not static,
            "design_lag": key != "before", "plant_lag": key != "before", "cutoff": 300.0 if key == "before" else 10.0,
            "engine": eng, "step_rms_A": [step, step], "vel_share_A": [vel] if static else None,
            "pos_share_A": [pos] if static else None, "dv_rms_V": [dv, dv], "peak_i": list(peak_i),
            "peak_V": [20.0, 20.0], "v_end_max": list(v_end)}


def _lab_data():
    comp = []
    for eng in ("analytic", "mujoco"):
        comp += [_comp_row("case1", "Table 1", "pd", eng, (1e-3, 1e-3), (1e-2, 1e-2), peak_i=(400.0, 3.0)),
                 _comp_row("case1", "Table 1", "lab", eng, (1e-3, -3e-3), (1e-2, 1e-2)),
                 _comp_row("case2", "L2_0.05_M2_1", "pd", eng, (2e-7, 2e-7), (1e-2, 1e-2)),
                 _comp_row("case2", "L2_0.05_M2_1", "lab", eng, (1e-7, -3e-7), (1e-3, 6e-3), wall=1.2)]
    agree = {"reference": [1e-7, 2e-7], "limit_rel": [0.001, 0.002], "ref_error": [0.001, 0.003],
             "rows": [{"dt": dt, "fig": [1e-7 + 1e-4 * dt, 2e-7 + 2e-4 * dt], "rel": [100 * dt] * 2,
                       "wall_s": 1e-4 / dt, "yardstick_s": 0.125, "load": 1.0, "max_dtheta": 1e-4,
                       "steps_per_sample": round(1e-3 / dt)}
                      for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4)]}
    case3 = [{"controller": "voltage", "engine": "analytic", "peak_i": [100.0, 5.0], "peak_V": [200.0, 12.0]},
             {"controller": "lab", "engine": "analytic", "peak_i": [20.0, 10.0], "peak_V": [40.0, 25.0]}]
    lag = []
    for case, dv in (("case1", 3.4), ("case2", 0.98)):
        for eng in ("analytic", "mujoco"):
            lag += [_lag_row(case, "before", eng, 2.0, 1.5, 0.1, dv=40.0),
                    _lag_row(case, "same", eng, 2.0, 1.5, 0.1, dv=30.0),
                    _lag_row(case, "static", eng, 0.5 if eng == "analytic" else 0.1, 0.2, 0.1, dv=4.0,
                             v_end=(47.0, 10.0) if (case, eng) == ("case2", "analytic") else (10.0, 10.0)),
                    _lag_row(case, "default", eng, 0.05, None, None, dv=dv)]
    speed = [{"engine": "analytic", "duration": 20.0, "wall_s": 0.2, "yardstick_s": 0.05, "yardsticks": 4.0,
              "load": (1.0, 2.0)},
             {"engine": "mujoco", "duration": 20.0, "wall_s": 0.45, "yardstick_s": 0.05, "yardsticks": 9.0,
              "load": (1.0, 2.0)}]
    return {"comparison": comp, "agreement": agree, "case3": case3, "lag": lag, "speed": speed}


def test_must_show_checks_each_bound():
    ms = LR.must_show(_lab_data(), mujoco_dt=5e-4)
    assert ms["current"] == {"value": 2.0, "bound": 30.0, "ok": True}
    assert ms["voltage"]["value"] == 50.0 and not ms["voltage"]["ok"]          # a hold end above 48 V
    assert ms["pd_peak_i"] == 400.0
    e = ms["engines"]["analytic"]
    assert [c["ok"] for c in e["case1_window"]] == [True, False]              # |−3e-3| > 2e-3
    assert [c["ok"] for c in e["case2_max"]] == [True, False]                 # 6e-3 > 5e-3
    assert [c["better"] for c in e["case2_vs_pd"]] == [True, False]           # 3e-7 is not below 2e-7
    assert ms["speed"]["analytic"]["ok"] and not ms["speed"]["mujoco"]["ok"]   # 9 > 8 yardsticks
    assert ms["speed"]["mujoco"]["bound"] == LR.SPEED_TARGETS["mujoco"] and ms["speed"]["mujoco"]["wall_s"] == 0.45
    assert ms["speed"]["mujoco"]["judged"]
    assert ms["agree_row"]["dt"] == 5e-4 and [c["judged"] for c in ms["rel"]] == [True, True]
    assert [c["ok"] for c in ms["case3"]] == [False]                          # V2 25 V > 24 V
    ch = ms["chatter"]
    assert not ch["case1", "analytic"]["ok"] and ch["case2", "mujoco"]["ok"]   # 3.4 V > 1.5 V ≥ 0.98 V
    assert ch["case2", "analytic"]["static"] == 4.0 and ch["case2", "analytic"]["before"] == 40.0
    assert ms["step_i"]["static"]["step_rms_A"][0] == 0.1 and ms["step_i"]["default"]["step_rms_A"][0] == 0.05


def test_must_show_does_not_judge_figures_below_the_references_own_error():
    data = _lab_data()
    data["agreement"]["ref_error"] = [0.4, 0.01]            # the reference is 40 % from itself: noise-level figures
    ms = LR.must_show(data, mujoco_dt=5e-4)
    assert [c["judged"] for c in ms["rel"]] == [False, False] and ms["ref_error"] == 0.4
    assert not LR.step_convergence(data["agreement"], {"reference": [0, 0], "rows": [{"fig": [0, 0]}]})["judged"]
    only = LR.must_show({"lag": data["lag"]})                # a subset of the parts: only its rows
    assert set(only) == {"chatter", "step_i"}


def test_picked_by_names_the_chatter_preference():
    assert LR.picked_by({"limited_by": "V_max"}) == "V_max"                      # the static design
    assert "chatter target, preferred and met" in LR.picked_by({"limited_by": "V_max", "chatter_met": True})
    assert "met nowhere" in LR.picked_by({"limited_by": "phase_deg", "chatter_met": False})


def test_step_convergence_recognises_a_first_order_error():
    agree = _lab_data()["agreement"]
    agree1 = {"reference": [1e-9, 1e-9], "rows": [{"dt": 5e-4, "fig": [5e-9, 1e-9]}, {"dt": 1e-4, "fig": [2e-9, 1e-9]}]}
    g = LR.step_convergence(agree, agree1)
    assert g["ratios"] == pytest.approx([1.0]) and g["first_order"] and g["limit_ok"] and g["judged"]
    assert g["slope"] == pytest.approx([1e-4, 2e-4])
    assert g["need"] == pytest.approx([0.02 * 1e-7 / 1e-4, 0.02 * 2e-7 / 2e-4])
    assert g["meet"]["dt"] == 1.25e-4 and g["meet_fast"]                      # rel = 1.25 % ≤ 2 %, 6.4 yardsticks
    assert g["yardsticks"][1e-3] == pytest.approx(0.8)
    assert g["best_fast"]["dt"] == 1.25e-4 and g["case1_shrinks"]
    assert g["case1_max_diff"] == pytest.approx(4e-9)
    slower = dict(agree, rows=[dict(r, fig=[f + 3e-8 for f in r["fig"]]) for r in agree["rows"]])
    assert not LR.step_convergence(slower, agree1)["first_order"]             # an offset: not first order


def test_digital_sensitivity_chatter_cutoff_lag_summaries():
    data = _lab_data()
    digital = [{"case": "case1", "variant": "Table 1", "outcome": "diverged", "t_fail": 3.0},
               {"case": "case2", "variant": "L2_0.05_M2_1", "outcome": "ran", "e_window": [1e-3, 1e-3],
                "at_limit": 0.4, "peak_i": [30.0, 30.0]}]
    g = LR.digital_summary(digital, data["comparison"])
    assert g["diverged"] == 1 and g["worse"] == 1 and g["lab_best"] == 3e-7 and g["all_above"]
    assert g["at_limit"] == (0.4, 0.4) and g["pd"][0] == [1e-3, 1e-3]
    mj = LR.row(data["comparison"], "case2", "L2_0.05_M2_1", "lab", "mujoco")
    mj["e_window"] = [1e-7, -5e-7]                     # the MuJoCo row is the worst: it counts too
    assert LR.digital_summary(digital, data["comparison"])["lab_best"] == 5e-7
    sens = [{"e_max": [1e-3, 1e-3]}, {"e_max": [3e-3, 1e-3]}, {"error": "no design"}]
    s = LR.sensitivity_summary(sens)
    assert len(s["ok"]) == 2 and s["bad"] == [sens[1]] and s["infeasible"] == 1
    c = LR.chatter_summary(data["lag"])
    assert c["velocity_cause"] and c["reduction"] == pytest.approx(4.0) and c["limits_kept"]
    assert c["dv_reduction"] == pytest.approx(40.0 / 0.98) and c["default"]["key"] == "default"
    assert c["static_peak_V"] == 47.0 and max(c["peak_V"]) == 47.0
    sweep = [{"cutoff": 300.0, "w": 1.0, "noise": {"case1 σ=1": "w = 1", "case2 σ=1": "infeasible"}},
             {"cutoff": 10.0, "w": 3.0, "noise": {"case1 σ=1": "w = 2", "case2 σ=1": "w = 2", "case2 σ=2": "no"}}]
    assert LR.cutoff_summary(sweep) == {"best": sweep[1], "feasible": [10.0]}
    eig = [{"rows": [{"no_lag": [0.9, 0.8], "lag": [0.9, 0.8003]}]}, {"rows": [{"no_lag": [0.5], "lag": [0.5001]}]}]
    assert LR.lag_shift(eig) == pytest.approx(3e-4)


def test_map_summary_and_power_rows():
    res = {("bska", 0.25, 0.02): {"hysteresis_V": 0.0}, ("bska", 0.5, 0.02): {"hysteresis_V": 3.0},
           ("bska", 1.0, 0.2): {"hysteresis_V": 3.0}, ("m2rate", 0.5, 0.25): {"hysteresis_V": 1.0},
           ("m2rate", 2.0, 1.0): {"hysteresis_V": 5.0}}
    m = SR.map_summary(res)
    assert m["zero_bs"] == [0.25] and m["widest_bska"] == (("bska", 0.5, 0.02), 3.0)     # the first on a tie
    assert m["widest_m2rate"] == (("m2rate", 2.0, 1.0), 5.0) and m["narrowest_m2rate"][1] == 1.0
    V = np.array([15.25, 29.25])
    fields = ("speed", "amplitude", "current", "p_elec", "p_ohm", "p_shaft", "p_friction", "p_damping", "p_motor1")
    up = SimpleNamespace(**{f: np.array([1.0, 2.0]) for f in fields})
    up.p_damping, up.current, up.speed = np.array([1.0, 1.5]), np.array([1.0, 4.0]), np.array([1.0, 10.0])
    down = SimpleNamespace(**{f: np.array([1.0, 2.0]) for f in fields})
    down.p_damping, down.current, down.speed = np.array([1.0, 0.2]), np.array([1.0, 2.0]), np.array([1.0, 20.0])
    p = SR.power_rows(SimpleNamespace(V=V, up=up, down=down), voltages=(15.0, 29.0))
    assert [(r["V"], r["branch"]) for r in p["rows"]] == [(15.25, "up"), (15.25, "down"), (29.25, "up"),
                                                          (29.25, "down")]
    assert p["V"] == 29.25 and p["share_up_pct"] == pytest.approx(75.0) and p["share_down_pct"] == pytest.approx(10.0)
    assert p["current_ratio"] == 2.0 and p["slower"] == 0.5


def test_map_jobs_cover_both_grids_in_order():
    jobs = SR.map_jobs()
    assert len(jobs) == len(SR.MAP_BS) * len(SR.MAP_KA) + len(SR.MAP_M2) * len(SR.MAP_RATE)
    assert jobs[0] == ("bska", SR.MAP_BS[0], SR.MAP_KA[0]) and jobs[-1] == ("m2rate", SR.MAP_M2[-1], SR.MAP_RATE[-1])


@pytest.mark.slow
def test_theory_map_is_zero_without_bistability_at_heavy_damping():
    bs, ka, width = SR.theory_map(bs=[3.0], ka=[1.0])
    assert width.shape == (1, 1) and width[0, 0] == 0.0


def _settings(delay_static=False, harmonics=(1.0, 2.0, 3.0)):
    design = {"w": 1.78, "rho": 1.0, "limited_by": "V_max", "chatter_met": True, "margin_required": 0.1}
    sensors = {"counts": 262144, "noise": 0.0, "seed": 0, "velocity_cutoff": 10.0}
    targets = {"phase_margin_deg": 45.0, "gain_margin_db": 6.0, "delay_margin_samples": 3.0, "ms_max": 2.0,
               "disk_alpha": 0.5, "chatter_rms_volts": 1.5}
    integral = {"structure": "integral", "delay": True, "rate": 1000.0, "sensors": sensors, "design": design,
                "targets": targets, "box": ["ks", "bs", "M2", "ka", "bv"], "box_fraction": 0.2,
                "harmonics": list(harmonics), "n_states": 26}
    static = {"structure": "static", "delay": delay_static, "rate": 1000.0, "sensors": sensors,
              "design": {"w": 2210.0, "limited_by": "V_max", "margin_required": 0.1},
              "check_poses": [[0, 0]] * 5, "mismatch": ["M2", "ks", "bs"]}
    return {"case": "case2", "default": "integral", "start_time": 3.0, "laws": {"integral": integral, "static": static}}


def test_setup_text_follows_the_laws_settings():
    from flexarm_mj.studies.lab_report_text import law_text, render

    st = _settings()
    text = render({"settings": st}, {"must_show": {}}, 1.0, sections=["setup"])
    integral, static = (next(ln for ln in text.splitlines() if ln.startswith(f'- Lab law (`structure="{k}"')) for k in
                        ("integral", "static"))
    assert "Kalman" in integral and "one sample of computation delay" in integral and "the default" in integral
    assert "internal model" in integral and "chatter target, preferred and met" in integral
    assert "filtered difference" in static and "no computation delay" in static and "selectable" in static
    assert "Kalman" not in static and "filtered difference" not in integral
    assert "## Setup" in text and "## Must show" not in text and "--sections setup" in text
    other = _settings(delay_static=True, harmonics=())
    assert "one sample of computation delay" in law_text("static", other["laws"]["static"], False)
    assert "internal model" not in law_text("integral", other["laws"]["integral"], True)
    st["default"] = "static"                                    # the default named from the settings
    first = next(ln for ln in render({"settings": st}, {"must_show": {}}, 1.0, sections=["setup"]).splitlines()
                 if ln.startswith("- Lab law"))
    assert "filtered difference" in first and "the default" in first


def test_report_sections_pick_their_parts_and_a_short_run_names_its_window():
    from flexarm_mj.errors import ParameterError
    from flexarm_mj.studies.lab_report_text import render

    assert LR.parts_of(["setup"]) == ("settings",) and LR.parts_of(None) == LR.PARTS
    assert LR.parts_of(["chatter", "setup"]) == ("settings", "lag_eigenvalues", "lag", "cutoff")
    assert set(p for n in LR.SECTIONS for p in LR.SECTIONS[n]) == set(LR.PARTS)   # every part feeds a section
    with pytest.raises(ParameterError, match="unknown lab-report section"):
        LR.parts_of(["setup", "chater"])
    with pytest.raises(ParameterError, match="unknown lab-report part"):
        LR.run_all(parts=["lag", "nothing"], progress=None)
    data = {k: v for k, v in _lab_data().items() if k not in ("case3", "agreement")}   # (no case-3 figures, no MuJoCo import)
    data["duration"] = 4.0
    text = render(data, LR.findings(data), 1.0, sections=["must_show"])
    assert "[3, 4]" in text and "[15, 20]" not in text and "--duration 4" in text
    assert "does NOT meet" in text.split("chatter: case1, RMS")[1].split("\n")[0]          # 3.4 V > 1.5 V
    assert "9.00 yardsticks" in text and "not judged" not in text
    data["speed"] = [dict(r, duration=4.0) for r in data["speed"]]       # a short run is timed, not judged
    text = render(data, LR.findings(data), 1.0, sections=["must_show"])
    assert text.count("not judged: the target is for 20 s runs") == 2 and "a 4 s case-2 lab run" in text


def test_lab_report_command_refuses_an_unknown_section_and_a_bad_duration(capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "lab_report.py"
    spec = importlib.util.spec_from_file_location("lab_report_cmd", path)
    cmd = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cmd)
    assert cmd.main(["--sections", "setup,chater"]) == 2
    assert "unknown lab-report section(s) chater" in capsys.readouterr().err
    assert cmd.main(["--sections", "setup", "--duration", "0"]) == 2
    assert "--duration must be > 0 s" in capsys.readouterr().err
