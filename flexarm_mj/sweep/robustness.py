"""The robustness report of a Monte-Carlo sweep: distributions, the fractions of runs inside the
drive limits and the stated error requirements, and a verdict computed from them.

Written beside the table by :func:`flexarm_mj.sweep.run` when the spec has ``[random]`` draws:
``robustness.json`` (every field of :func:`robustness`) and ``robustness.md`` (the same, as text);
the figures are :mod:`flexarm_mj.sweep.robustness_figures`.

Definitions (over all n runs of the table; a run that is not ``ok`` counts as outside everything):

- |e1|, |e3|: the highest |link error| over the metric window [rad] (the rows' ``e1``, ``e3``);
  peak |i|, |V|: over the whole run, per motor [A], [V].
- inside the drive limits: every peak |i| and |V| stays below its limit by more than
  :data:`AT_LIMIT` relative. The drive clips at its limits, so a run that needed more sits at a
  limit (to rounding), and "inside" means "never saturated". Runs without a drive (the
  continuous laws: NaN limits) have no limits to check; the fraction is then None.
- inside the requirements: |e1| ≤ ``e1_max`` and |e3| ≤ ``e3_max`` (those stated in
  ``[requirements]``).
- verdict: ``meets`` when the fraction of runs inside both is at least ``yield`` (default 1:
  every run), ``misses`` otherwise, ``distributions only`` when neither limits nor requirements
  apply (then no fraction "inside" is stated: there is nothing to be inside of), ``no run ok`` when
  no run finished ``ok``.
- names: a peak has a ``limit`` (the drive's) and ``at_limit`` (ok runs that reached it); an error
  has a ``requirement`` and ``over_requirement`` (ok runs above it), never ``at_limit``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexarm_mj.model.fileio import write_json, write_text
from flexarm_mj.sweep.table import read_table

__all__ = ["QUANTITIES", "AT_LIMIT", "REPORT_JSON", "REPORT_MD", "robustness", "describe", "render",
           "write_report"]

#: The distributed quantities: (column, what, unit, limit column or None).
QUANTITIES = (("e1", "max |e1| (link 1) over the window", "rad", None),
              ("e3", "max |e3| (link 2) over the window", "rad", None),
              ("peak_i1", "peak |i1| over the run", "A", "i_max1"),
              ("peak_i2", "peak |i2| over the run", "A", "i_max2"),
              ("peak_V1", "peak |V1| over the run", "V", "V_max1"),
              ("peak_V2", "peak |V2| over the run", "V", "V_max2"))
#: A peak within this fraction of its limit counts as at the limit (the drive clipped the command).
AT_LIMIT = 1e-9
#: File names of the report in the sweep's folder.
REPORT_JSON, REPORT_MD = "robustness.json", "robustness.md"
_PERCENTILES = (5.0, 50.0, 95.0, 99.0)
_VERDICT_TEXT = {
    "meets": "meets the stated yield: {inside:.1%} of {n} runs inside {what} (≥ {yield_:.1%} required)",
    "misses": "misses the stated yield: {inside:.1%} of {n} runs inside {what} (< {yield_:.1%} required)",
    "distributions only": "distributions only: no drive limits and no [requirements] to check",
    "no run ok": "no run finished ok: {n} runs, none with figures to check",
}


def _stats(v: np.ndarray) -> dict:
    v = v[np.isfinite(v)]
    if not v.size:
        return {"runs": 0}
    out = {"runs": int(v.size), "min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}
    out.update({f"p{p:g}": float(np.percentile(v, p)) for p in _PERCENTILES})
    return out


def robustness(table: dict, spec) -> dict:
    """The report's fields, computed from the table of a Monte-Carlo sweep.

    Parameters
    ----------
    table : dict
        ``{column: ndarray}`` (:func:`flexarm_mj.sweep.read_table`).
    spec : SweepSpec

    Returns
    -------
    dict
        ``runs``, ``counts`` (per status), ``drawn`` (:func:`describe`), ``window`` [s],
        ``quantities`` (per column: ``what``, ``unit``, statistics over the ok runs — ``min``,
        ``mean``, ``p5``, ``p50``, ``p95``, ``p99``, ``max`` — a peak's ``limit`` [unit] when every
        ok run shares one and ``at_limit`` [runs], an error's ``requirement`` [rad] and
        ``over_requirement`` [runs]), ``worst`` (per column: ``point``, ``value``), ``requirements``
        (as stated), the fractions of all runs ``inside_limits`` (None without drive limits),
        ``inside_requirements`` (None without requirements), ``inside_both`` (None when neither
        applies), ``yield`` and
        ``verdict`` (a key of the verdict texts) with its ``verdict_text``.
    """
    status = np.asarray(table["status"], dtype=object)
    n = int(status.size)
    ok = status == "ok"
    quantities, worst = {}, {}
    limited = np.ones(n, bool)
    has_limits = False
    for col, what, unit, lim_col in QUANTITIES:
        v = np.abs(np.asarray(table[col], float))
        v_ok = np.where(ok, v, np.nan)
        q = {"what": what, "unit": unit, **_stats(v_ok)}
        if lim_col is not None:
            lim = np.asarray(table[lim_col], float)
            finite = ok & np.isfinite(lim)
            if finite.any():
                has_limits = True
                limited &= ~finite | (v < lim * (1.0 - AT_LIMIT))
                q["at_limit"] = int((finite & ~(v < lim * (1.0 - AT_LIMIT))).sum())
                shared = np.unique(lim[finite])
                q["limit"] = float(shared[0]) if shared.size == 1 else None
        quantities[col] = q
        if np.isfinite(v_ok).any():
            i = int(np.nanargmax(v_ok))
            worst[col] = {"point": int(table["point"][i]), "value": float(v_ok[i])}
    req = dict(spec.requirements)
    meets = ok.copy()
    for col, key in (("e1", "e1_max"), ("e3", "e3_max")):
        if key in req:
            within = np.abs(np.asarray(table[col], float)) <= req[key]
            meets &= within
            if col in quantities:         # the requirement in the table's limit columns
                quantities[col]["requirement"] = float(req[key])
                quantities[col]["over_requirement"] = int((ok & ~within).sum())
    has_req = "e1_max" in req or "e3_max" in req
    inside_limits = ok & limited
    both = inside_limits & meets
    yield_ = float(req.get("yield", 1.0))
    frac = (lambda m: float(m.sum()) / n if n else 0.0)
    if not ok.any():
        verdict = "no run ok"
    elif not (has_limits or has_req):
        verdict = "distributions only"
    else:
        verdict = "meets" if frac(both) >= yield_ else "misses"
    what = " and ".join(w for w, on in (("the drive limits", has_limits), ("the error requirements", has_req)) if on)
    return {"runs": n, "counts": {s: int((status == s).sum()) for s in ("ok", "unstable", "error")},
            "drawn": describe(spec), "window": [float(w) for w in spec.window], "quantities": quantities,
            "worst": worst, "requirements": req,
            "inside_limits": frac(inside_limits) if has_limits else None,
            "inside_requirements": frac(meets) if has_req else None,
            "inside_both": frac(both) if (has_limits or has_req) else None, "yield": yield_, "verdict": verdict,
            "verdict_text": _VERDICT_TEXT[verdict].format(inside=frac(both), n=n, what=what or "-",
                                                          yield_=yield_)}


def _unit(key: str) -> str:
    from flexarm_mj.sweep.units import UNITS

    return f" {UNITS[key]}" if key in UNITS and UNITS[key] != "1" else ""


def describe(spec) -> dict:
    """What a Monte-Carlo spec draws, as short phrases: ``draws`` (one per ``[random]`` key),
    ``noise``, ``design`` and ``runs`` (n × grid points)."""
    draws = []
    for key, d in spec.random.items():
        u = _unit(key)
        if d["dist"] == "uniform_rel":
            draws.append(f"{key} uniform ±{100 * d['rel']:g} % around {d['nominal']:g}{u}")
        elif d["dist"] == "uniform":
            draws.append(f"{key} uniform in [{d['low']:g}, {d['high']:g}]{u}")
        elif d["dist"] == "loguniform":
            draws.append(f"{key} log-uniform in [{d['low']:g}, {d['high']:g}]{u}")
        else:
            draws.append(f"{key} normal, mean {d['mean']:g}{u}, sd {d['sd']:g}{u}")
    noise = spec.fixed.get("noise")
    if "noise" in spec.grid:
        noise_text = f"sensor noise σ ∈ {{{', '.join(f'{v:g}' for v in spec.grid['noise'])}}} counts"
    elif noise:
        noise_text = f"sensor noise σ = {noise:g} count{'s' if noise != 1 else ''}"
    else:
        noise_text = "no sensor noise"
    if noise or "noise" in spec.grid:
        noise_text += (", one noise seed per draw" if spec.derives_noise_seeds
                       else f", seed {spec.fixed.get('seed', 'per grid value')}")
    from flexarm_mj.model.cases import get_case

    nominal = get_case(spec.case).default_params().as_dict()
    if spec.design is None:
        design = "the controller's default design" + (" (on each plant's own parameters)"
                                                       if spec.controller == "lab" else "")
    elif spec.design == nominal:
        design = "design on the nominal parameters"
    else:
        design = "design on " + ", ".join(f"{k} = {v:g}" for k, v in spec.design.items() if v != nominal[k])
    grid = int(np.prod([len(v) for v in spec.grid.values()])) if spec.grid else 1
    runs = f"{spec.n} draws" + (f" × {grid} grid points" if grid > 1 else "")
    return {"draws": draws, "noise": noise_text, "design": design, "runs": runs}


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.3g}"


def render(rep: dict, spec) -> str:
    """The report as Markdown (every number from the fields of :func:`robustness`)."""
    d = rep["drawn"]
    lines = [f"# Robustness: {spec.case}, {spec.controller}, {spec.engine} ({d['runs']})", "",
             f"Drawn: {'; '.join(d['draws'])}. {d['noise'].capitalize()}; {d['design']}. "
             f"Window {rep['window'][0]:g}–{rep['window'][1]:g} s.", "",
             f"Runs: {rep['runs']} ({', '.join(f'{k} {v}' for k, v in rep['counts'].items())}).", "",
             f"**Verdict: {rep['verdict_text']}.**", "",
             "| quantity | unit | min | p5 | median | p95 | p99 | max | limit (errors: requirement) "
             "| runs at the limit (errors: over the requirement) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for col, q in rep["quantities"].items():
        what = q["what"].replace("|", "\\|")       # a literal bar inside a Markdown table cell
        if not q["runs"]:
            lines.append(f"| {what} | {q['unit']} | no ok run with this quantity |" + " – |" * 7)
            continue
        lines.append(f"| {what} | {q['unit']} | {_fmt(q['min'])} | {_fmt(q['p5'])} | {_fmt(q['p50'])} | "
                     f"{_fmt(q['p95'])} | {_fmt(q['p99'])} | {_fmt(q['max'])} | "
                     f"{_fmt(q.get('limit', q.get('requirement')))} | {q.get('at_limit', q.get('over_requirement', '–'))} |")
    req = rep["requirements"]
    stated = ", ".join(f"|e{k[1]}| ≤ {req[k]:g} rad" for k in ("e1_max", "e3_max") if k in req)
    pct = (lambda v: "–" if v is None else f"{v:.1%}")
    lines += ["", f"- inside the drive limits (never saturated): {pct(rep['inside_limits'])} of the runs",
              f"- inside the requirements ({stated or 'none stated'}): {pct(rep['inside_requirements'])}",
              (f"- inside both: {pct(rep['inside_both'])} (required yield {rep['yield']:.1%})"
               if rep["inside_both"] is not None else "- inside both: – (no limits and no requirements to be inside of)"),
              ""]
    for col, w in rep["worst"].items():
        lines.append(f"- largest {rep['quantities'][col]['what']}: {w['value']:.3g} "
                     f"{rep['quantities'][col]['unit']} at point {w['point']}")
    return "\n".join(lines) + "\n"


def write_report(out, spec) -> list[Path]:
    """Compute the report from ``out/results.parquet`` and write ``robustness.json`` and
    ``robustness.md`` beside it (atomically). Returns the paths."""
    out = Path(out)
    rep = robustness(read_table(out), spec)
    return [write_json(out / REPORT_JSON, rep), write_text(out / REPORT_MD, render(rep, spec))]
