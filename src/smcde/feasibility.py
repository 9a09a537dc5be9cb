"""Can the input limit track the reference at all? (Section 2 against Figure 1)

Exact tracking (y = y_d for all t) needs, from Eq. 1,

    u_req(t) = (y_d^(n) - f(y_d, ..., y_d^(n-1), t) - d(t)) / b.

With d unknown inside [-D, D] the need spans [u_req(-D), u_req(+D)]; if that
interval leaves [u_min, u_max] at some t, *no* controller can keep y = y_d there.
In particular if |b| min(u_max, -u_min) <= D the actuator cannot even cancel the
worst-case disturbance. The sliding-mode law also asks for the switching
authority eta / |b_hat| on top of the feed-forward (Theorem 3.1 needs eta >= D).
This module computes these numbers and a plain verdict.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .errors import ScenarioError
from .plant import Plant, f_callable
from .reference import Reference
from .scenario import Scenario

__all__ = ["FeasibilityReport", "feasibility"]


@dataclass(frozen=True)
class FeasibilityReport:
    """What exact tracking needs from the actuator, against its limits.

    Attributes
    ----------
    disturbance_bound : float
        D used (``plant.disturbance_bound``, or max |d| over the run).
    disturbance_bound_source : str
        ``"scenario"`` or ``"max |d| over the run"``.
    authority : float
        |b| min(u_max, -u_min): the largest disturbance the actuator can cancel.
    authority_exceeds_disturbance : bool
        authority > D.
    peak_required_u : float
        max over t of |u_req| for the worst-case disturbance in [-D, D].
    required_exceeds_limit_fraction : float
        Share of samples where the worst-case need leaves [u_min, u_max].
    peak_required_u_actual : float
        max over t of |u_req| with the scenario's actual d(t).
    actual_exceeds_limit_fraction : float
        Share of samples where the need with the actual d(t) leaves the limits.
    eta_covers_disturbance : bool
        eta >= D (Theorem 3.1).
    switching_demand : float
        eta / |b_hat|: control the switching term alone asks for.
    peak_nominal_control : float
        max over t of |feed-forward| + eta / |b_hat|, the law's demand on the sliding
        manifold, with f-hat and b_hat.
    switching_fits : bool
        peak_nominal_control within the limits.
    feasible : bool
        Exact tracking is possible under the worst-case disturbance and the law's
        assumptions hold (authority > D, need within limits, eta >= D, switching fits).
    verdict : str
        One plain sentence per finding.
    """

    disturbance_bound: float
    disturbance_bound_source: str
    authority: float
    authority_exceeds_disturbance: bool
    peak_required_u: float
    required_exceeds_limit_fraction: float
    peak_required_u_actual: float
    actual_exceeds_limit_fraction: float
    eta_covers_disturbance: bool
    switching_demand: float
    peak_nominal_control: float
    switching_fits: bool
    feasible: bool
    verdict: str

    def to_dict(self) -> dict:
        """JSON-ready mapping (the ``feasibility`` entry of ``metrics.json``)."""
        return asdict(self)

    @property
    def headline(self) -> str:
        """The first sentence of the verdict."""
        first = self.verdict.split(". ")[0]
        return first if first.endswith(".") else first + "."


def feasibility(scenario: Scenario, *, b_hat: float | None = None) -> FeasibilityReport:
    """Feasibility of the scenario's reference under its input limit.

    Parameters
    ----------
    scenario : Scenario
    b_hat : float, optional
        Estimate used by the controller; default ``controller.b_hat``.

    Returns
    -------
    FeasibilityReport

    Examples
    --------
    >>> from smcde import load_scenario
    >>> feasibility(load_scenario("paper-motor")).authority_exceeds_disturbance
    False
    """
    plant = Plant.from_scenario(scenario)
    ref = Reference.from_scenario(scenario)
    ctrl = scenario.controller
    b_hat = ctrl.b_hat if b_hat is None else b_hat
    if isinstance(b_hat, str):
        raise ScenarioError("controller.b_hat = 'estimate': pass the estimate, "
                            "feasibility(scenario, b_hat=...)")
    t = np.arange(scenario.simulation.n_samples) * scenario.simulation.sample_time
    yd = ref.evaluate(t)
    n = plant.order
    f = np.vectorize(f_callable(plant.f, n), otypes=[float])
    base = yd[:, n] - f(*yd[:, :n].T, t)
    d = plant.disturbance_on_grid(t)
    if scenario.plant.disturbance_bound is not None:
        bound, source = scenario.plant.disturbance_bound, "scenario"
    else:
        bound, source = float(np.max(np.abs(d))), "max |d| over the run"
    lo, hi = plant.u_min, plant.u_max
    need = np.stack([(base - bound) / plant.b, (base + bound) / plant.b])
    actual = (base - d) / plant.b
    out_worst = np.any((need < lo) | (need > hi), axis=0)
    out_actual = (actual < lo) | (actual > hi)
    authority = abs(plant.b) * min(hi, -lo)
    nominal = float(np.max(np.abs(base / b_hat))) + ctrl.eta / abs(b_hat)
    report = dict(
        disturbance_bound=bound,
        disturbance_bound_source=source,
        authority=authority,
        authority_exceeds_disturbance=bool(authority > bound),
        peak_required_u=float(np.max(np.abs(need))),
        required_exceeds_limit_fraction=float(np.mean(out_worst)),
        peak_required_u_actual=float(np.max(np.abs(actual))),
        actual_exceeds_limit_fraction=float(np.mean(out_actual)),
        eta_covers_disturbance=bool(ctrl.eta >= bound),
        switching_demand=ctrl.eta / abs(b_hat),
        peak_nominal_control=nominal,
        switching_fits=bool(nominal <= min(hi, -lo)),
    )
    report["feasible"] = bool(report["authority_exceeds_disturbance"]
                              and not np.any(out_worst) and report["eta_covers_disturbance"]
                              and report["switching_fits"])
    report["verdict"] = _verdict(report, plant, lo, hi, ctrl.eta, b_hat)
    return FeasibilityReport(**report)


def _verdict(r: dict, plant: Plant, lo: float, hi: float, eta: float, b_hat: float) -> str:
    lines = []
    big_d = r["disturbance_bound"]
    limit = min(hi, -lo)
    if not r["authority_exceeds_disturbance"]:
        lines.append(
            f"INFEASIBLE: |b| u_max = {abs(plant.b):g} x {limit:g} = {r['authority']:.4g} "
            f"<= D = {big_d:g}. The actuator cannot cancel the worst-case disturbance, so no "
            "controller can guarantee tracking against it; Theorem 3.1 does not apply.")
    if r["required_exceeds_limit_fraction"] > 0:
        lines.append(
            f"Exact tracking under the worst-case disturbance needs |u| up to "
            f"{r['peak_required_u']:.4g} > limit {limit:g} during "
            f"{100 * r['required_exceeds_limit_fraction']:.1f} % of the run.")
    if r["actual_exceeds_limit_fraction"] > 0:
        lines.append(
            f"Even with the actual d(t), exact tracking needs |u| up to "
            f"{r['peak_required_u_actual']:.4g} during "
            f"{100 * r['actual_exceeds_limit_fraction']:.1f} % of the run: tracking errors "
            "there are forced by the limit, not by the controller.")
    if not r["eta_covers_disturbance"]:
        lines.append(f"eta = {eta:g} < D = {big_d:g}: Theorem 3.1's condition eta >= D fails.")
    if not r["switching_fits"]:
        lines.append(
            f"The law asks for up to {r['peak_nominal_control']:.4g} on the sliding manifold "
            f"(switching eta/|b_hat| = {eta:g}/{abs(b_hat):g} = {r['switching_demand']:.4g}) "
            f"> limit {limit:g}: the input will saturate even when tracking.")
    if r["feasible"]:
        lines.insert(0, f"FEASIBLE: |b| u_max = {r['authority']:.4g} > D = {big_d:g}; exact "
                        f"tracking needs |u| <= {r['peak_required_u']:.4g} within the limit "
                        f"{limit:g}, and eta >= D.")
    elif r["authority_exceeds_disturbance"]:
        lines.insert(0, "NOT GUARANTEED: the limit allows cancelling the disturbance, but:")
    return " ".join(lines)
