"""Eq. 18 of the paper against our LQR designs: gaps entry by entry, signs, stability of Eq. 18.

The paper's law is U = K e. Ours is ``u = −K(x − x̃) = K e`` (python-control's convention), so a
design and Eq. 18 are compared directly; a corrected-model design is compared with its sign flipped
(negative feedback on the motor angle). All gaps are relative differences in percent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.control import design as D
from flexarm_mj.model.params import ArmParams

__all__ = ["MAIN_ENTRIES", "ENTRY_NAMES", "Eq18Comparison", "eq18_comparison", "rel_pct"]

#: The entries Q/R and the motor fix (position gains ≈ 7.07e5 A/rad, motor-velocity gains ≈ 74.7 A s/rad).
MAIN_ENTRIES = ((0, 0), (0, 4), (0, 5), (1, 2), (1, 6), (1, 7))
#: "k11".."k28", row-major over K (2, 8).
ENTRY_NAMES = tuple(f"k{i + 1}{j + 1}" for i in range(2) for j in range(8))
#: The design the simulations use (Table 1 parameters, p_ij at θ2 = π/2).
SIM_POINT = "printed_A_theta2_pi2"


def rel_pct(ours, ref):
    """Relative difference 100·(ours − ref)/|ref| [%] (arrays broadcast)."""
    return (np.asarray(ours, float) - ref) / np.abs(ref) * 100.0


@dataclass
class Eq18Comparison:
    """Our LQR gains against Eq. 18.

    Attributes
    ----------
    designs : dict
        ``"<model> @ <point>"`` -> :class:`~flexarm_mj.control.design.LQRDesign` for both models and every
        point of :data:`flexarm_mj.control.design.OPERATING_POINTS`.
    rows : list of dict
        Per design: ``label, model, point, sign`` (+1 printed, −1 corrected: the factor applied before
        comparing), ``residual``, ``max_re`` [1/s], ``main_gap_pct``, ``all_gap_pct`` (max |Δ| in %),
        ``signs_equal`` (how many of the 16 entries of sign·K have Eq. 18's sign), ``main_signs_equal``
        (of the 6 main entries).
    scan : dict
        The printed model's A (no gravity Jacobian) scanned over θ2 ∈ [0, π] (361 points): ``theta2``
        [rad] of the best match, ``K`` (2, 8), ``main_gap_pct``, ``all_gap_pct``.
    eq18_on_corrected_max_re : float
        Max real part [1/s] of the eigenvalues of A − B·K_Eq18 with A, B the corrected model at the
        case-1 reference (> 0: Eq. 18 is unstable on the corrected physics).
    entries : list of dict
        Per entry (``name``, ``main``, ``paper``): ``printed_pi2``, ``printed_0``, ``corrected_pi2_flipped``
        gains and their ``d_*`` gaps [%].
    """

    designs: dict
    rows: list
    scan: dict
    eq18_on_corrected_max_re: float
    entries: list = field(default_factory=list)

    def row(self, label: str) -> dict:
        """The row of one design, e.g. ``"printed @ printed_A_theta2_pi2"``."""
        return next(r for r in self.rows if r["label"] == label)

    @property
    def printed_signs_match(self) -> bool:
        """True if every printed-model design has Eq. 18's sign in all 16 entries."""
        return all(r["signs_equal"] == 16 for r in self.rows if r["model"] == "printed")

    @property
    def corrected_eq18_unstable(self) -> bool:
        """True if Eq. 18 destabilises the corrected model linearised at the case-1 reference."""
        return self.eq18_on_corrected_max_re > 0


def _gaps(K: np.ndarray) -> tuple[float, float, np.ndarray]:
    r = np.abs(K / D.PAPER_K - 1) * 100
    return max(r[i, j] for i, j in MAIN_ENTRIES), float(r.max()), r


def eq18_comparison(params: ArmParams | None = None, n_scan: int = 361) -> Eq18Comparison:
    """Design the paper's LQR at every operating point on both models and compare with Eq. 18.

    Parameters
    ----------
    params : ArmParams, optional
        Table 1 (default): the paper reports one K.
    n_scan : int
        Points of the θ2 scan of the printed A over [0, π].
    """
    params = params or ArmParams()
    designs = {f"{model} @ {pt}": D.design_lqr(params, model=model, point=pt)
               for model in ("printed", "corrected") for pt in D.OPERATING_POINTS}
    rows = []
    for label, d in designs.items():
        sgn = 1.0 if d.model == "printed" else -1.0
        main, worst, _ = _gaps(sgn * d.K)
        same = np.sign(sgn * d.K) == np.sign(D.PAPER_K)
        rows.append({"label": label, "model": d.model, "point": d.point, "sign": sgn, "residual": d.residual,
                     "max_re": float(d.E.real.max()), "main_gap_pct": float(main), "all_gap_pct": worst,
                     "signs_equal": int(same.sum()), "main_signs_equal": int(sum(same[i, j] for i, j in MAIN_ENTRIES))})
    best = None
    for th in np.linspace(0, np.pi, n_scan):
        x = np.zeros(8)
        x[2] = x[6] = th
        A, B = D.linearize(params, x, None, "printed", include_gravity=False)
        K, _, _ = D.lqr(A, B)
        score = np.max(np.abs(np.log(np.abs(K / D.PAPER_K))))
        if best is None or score < best[0]:
            best = (score, th, K)
    main, worst, _ = _gaps(best[2])
    scan = {"theta2": float(best[1]), "K": best[2], "main_gap_pct": float(main), "all_gap_pct": worst}
    dc = designs[f"corrected @ {SIM_POINT}"]
    Ac = designs["corrected @ case1_ref"].A
    Ec = np.linalg.eigvals(Ac - dc.B @ D.PAPER_K)
    dp, d0 = designs[f"printed @ {SIM_POINT}"], designs["printed @ printed_A"]
    entries = []
    for k, (i, j) in enumerate((i, j) for i in range(2) for j in range(8)):
        pk = D.PAPER_K[i, j]
        e = {"name": ENTRY_NAMES[k], "main": (i, j) in MAIN_ENTRIES, "paper": float(pk),
             "printed_pi2": float(dp.K[i, j]), "printed_0": float(d0.K[i, j]),
             "corrected_pi2_flipped": float(-dc.K[i, j])}
        for key in ("printed_pi2", "printed_0", "corrected_pi2_flipped"):
            e["d_" + key] = float(rel_pct(e[key], pk))
        entries.append(e)
    return Eq18Comparison(designs=designs, rows=rows, scan=scan, eq18_on_corrected_max_re=float(Ec.real.max()),
                          entries=entries)
