"""analysis.md opens with computed verdicts against the lab design's loop targets, reports a sampled
loop's poles near z = 0 as fast modes with |z| (never as frequencies above Nyquist), and labels the
operating time of bode.png beside the table's worst-over-times margins."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.analysis.loop import LOOPS
from flexarm_mj.analysis.loop_report import bode_time, report_markdown, verdicts
from flexarm_mj.control.targets import LAB_TARGETS, LoopTargets


@pytest.fixture(scope="module")
def lab1():
    return fm.analyze("case1", "lab")


def _misses(r, t: LoopTargets) -> set[str]:
    """The (loop, margin) pairs below ``t``, computed here from the margins."""
    out = set()
    for n in LOOPS:
        m = r.margins[n]
        lo, hi = m["gain_db"]
        h = r.period
        out |= {(n, k) for k, bad in [("phase margin", m["phase_deg"] < t.phase_margin_deg),
                                      ("upper gain margin", math.isfinite(hi) and hi < t.gain_margin_db),
                                      ("lower gain margin", math.isfinite(lo) and -lo < t.gain_margin_db),
                                      ("delay margin", m["delay_s"] / h < t.delay_margin_samples),
                                      ("peak sensitivity", r.sensitivity_peak[n] > t.ms_max)] if bad}
    if r.margins["disk"]["alpha"] < t.disk_alpha:
        out.add(("disk", "disk margin"))
    return out


def _named(lines: list[str]) -> set[tuple[str, str]]:
    out = set()
    for v in lines:
        if v.startswith("disk margin"):
            out.add(("disk", "disk margin"))
        else:
            n, rest = v.split(": ", 1)
            out.add((n, re.match(r"(phase margin|upper gain margin|lower gain margin|delay margin|peak sensitivity)",
                                 rest).group(1)))
    return out


def test_the_verdict_opens_the_report_and_names_every_missed_target_with_its_value(lab1):
    text = report_markdown(lab1)
    sections = re.findall(r"^## (.+)$", text, flags=re.M)
    assert sections[0] == "Verdict"
    found = verdicts(lab1)
    assert _named(found) == _misses(lab1, LAB_TARGETS)
    verdict = text[:text.index("## Setting")]
    assert (f"**{len(found)} missed**" if found else "**every margin met**") in verdict
    for v in found:
        assert f"- {v}" in verdict
    for n in LOOPS:       # each missed phase margin named with its value (whatever the design)
        pm = lab1.margins[n]["phase_deg"]
        if pm < LAB_TARGETS.phase_margin_deg:
            assert f"{n}: phase margin {pm:.1f}° < {LAB_TARGETS.phase_margin_deg:g}°" in found


def test_verdicts_follow_the_targets_not_copied_numbers(lab1):
    """Other targets, other verdicts: with every target met by construction, none is named."""
    lax = LoopTargets(phase_margin_deg=0.0, gain_margin_db=0.0, delay_margin_samples=0.0, ms_max=math.inf,
                      disk_alpha=0.0)
    assert verdicts(lab1, lax) == []
    strict = dataclasses.replace(lax, ms_max=0.5)      # Ms ≥ 1 always: both loops miss it
    assert _named(verdicts(lab1, strict)) == {(n, "peak sensitivity") for n in LOOPS}


def test_fast_sampled_poles_are_listed_by_z_not_as_frequencies_above_nyquist(lab1):
    text = report_markdown(lab1)
    modes = text[text.index("## Modes"):text.index("max |z|")]
    nyquist = 0.5 / lab1.period
    table = modes[:modes.index("Fast modes")]
    freqs = [float(f) for f in re.findall(r"^\| ([\d.e+-]+) \| [\d.]+ \|", table, flags=re.M)]
    assert freqs and max(freqs) <= nyquist
    zs = [float(z) for z in re.findall(r"^\| ([\d.e+-]+) \| \w+ \|$", modes[modes.index("Fast modes"):], flags=re.M)]
    expected = sorted(abs(np.exp(m.pole * lab1.period)) for m in lab1.modes if m.frequency_hz > nyquist)
    assert len(zs) == len(expected) > 0
    assert np.allclose(sorted(zs), expected, rtol=5e-3)


def test_bode_time_is_stated_beside_the_worst_over_times_table():
    """Frozen times: the report says at which time bode.png draws each loop, and the figure's titles say it too."""
    r = fm.analyze("case2", "pd")
    text = report_markdown(r)
    for n in LOOPS:
        t = bode_time(r, n).at[0]
        assert f"{n} t = {t:.4g} s" in text
        assert bode_time(r, n).margins[n]["phase_deg"] == min(f.margins[n]["phase_deg"] for f in r.frozen)
    assert "The worst of each margin over the frozen times" in text
    from flexarm_mj.analysis.loop_report import bode_figure

    fig = bode_figure(r)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert len(titles) == 2 and all("its smallest PM; analysis.md: worst over all times" in t for t in titles)
    found = verdicts(r)
    assert any(v.startswith("motor2: crossover") and "Nyquist frequency" in v for v in found)
