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
import sympy as sp

from ..scenario.expressions import T, state_symbols
from ..scenario.spec import Scenario
from .plant import Plant
from .problem import Problem, resolve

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
    max_abs_disturbance : float
        max |d| of the scenario's own d(t) over the run (at the RK4 stage times).
    disturbance_bound_understated : bool
        The scenario's d(t) exceeds the stated D somewhere.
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
    undefined_fraction : float
        Share of samples where f(y_d, t) is not finite (cannot be assessed there).
    eta_covers_disturbance : bool
        eta >= D (Theorem 3.1).
    sign_matches : bool
        sign(b_hat) = sign(b); otherwise the law pushes the wrong way.
    eta_covers_mismatch : bool
        eta >= D + |b - b_hat| max(u_max, -u_min): the switching gain also covers the
        term (b - b_hat) u that an imperfect estimate adds to s'.
    switching_demand : float
        eta / |b_hat|: control the switching term alone asks for.
    peak_nominal_control : float
        max over t of |feed-forward +- eta / |b_hat||, the law's demand on the sliding
        manifold, with f-hat and b_hat.
    switching_fits : bool
        feed-forward + eta/|b_hat| <= u_max and feed-forward - eta/|b_hat| >= u_min at
        every sample (each side against its own limit).
    feasible : bool
        Exact tracking is possible under the worst-case and the actual disturbance,
        and the law's conditions hold.
    verdict : str
        FEASIBLE, NOT GUARANTEED (possible, but the controller's conditions fail) or
        INFEASIBLE (no controller can track), then one sentence per finding.
    """

    disturbance_bound: float
    disturbance_bound_source: str
    max_abs_disturbance: float
    disturbance_bound_understated: bool
    authority: float
    authority_exceeds_disturbance: bool
    peak_required_u: float
    required_exceeds_limit_fraction: float
    peak_required_u_actual: float
    actual_exceeds_limit_fraction: float
    undefined_fraction: float
    eta_covers_disturbance: bool
    sign_matches: bool
    eta_covers_mismatch: bool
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


def _on_reference(expr, yd: np.ndarray, t: np.ndarray, n: int) -> np.ndarray:
    fn = sp.lambdify((*state_symbols(n), T), expr, modules="numpy")
    with np.errstate(all="ignore"):
        values = np.asarray(fn(*yd[:, :n].T, t), dtype=float)
    return np.broadcast_to(values, t.shape).astype(float)


def _max(a: np.ndarray) -> float:
    finite = a[np.isfinite(a)]
    return float(np.max(finite)) if finite.size else float("nan")


def feasibility(problem: Problem | Scenario, *, b_hat: float | None = None,
                params_hat: dict[str, float] | None = None) -> FeasibilityReport:
    """Feasibility of the reference under the input limit, for the controller that runs.

    Parameters
    ----------
    problem : Problem or Scenario
        A resolved problem; a scenario is resolved first (:func:`resolve`, with
        ``b_hat`` and ``params_hat`` when ``controller.b_hat = "estimate"``).
    b_hat, params_hat : optional
        Only with a scenario: the estimates, as for :func:`resolve`.

    Returns
    -------
    FeasibilityReport

    Examples
    --------
    >>> from smcde import load_scenario
    >>> feasibility(load_scenario("paper-motor"), b_hat=23.0).authority_exceeds_disturbance
    False
    """
    if isinstance(problem, Scenario):
        problem = resolve(problem, b_hat=b_hat, params_hat=params_hat)
    elif b_hat is not None or params_hat is not None:
        raise TypeError("feasibility(problem): b_hat and params_hat belong to the problem; "
                        "pass them to resolve()")
    plant, ctrl = problem.plant, problem.scenario.controller
    b_hat = problem.controller.b_hat
    t, yd, n = problem.t, problem.yd, plant.order
    base = yd[:, n] - _on_reference(plant.f_true, yd, t, n)
    ff = (yd[:, n] - _on_reference(problem.f_hat, yd, t, n)) / b_hat
    undefined = ~np.isfinite(base) | ~np.isfinite(ff)
    d = problem.disturbance
    max_d = float(np.max(np.abs(problem.d_fine)))
    bound, source = problem.disturbance_bound, problem.disturbance_bound_source
    lo, hi = plant.u_min, plant.u_max
    need = np.stack([(base - bound) / plant.b, (base + bound) / plant.b])
    actual = (base - d) / plant.b
    with np.errstate(invalid="ignore"):
        out_worst = np.any((need < lo) | (need > hi), axis=0)
        out_actual = (actual < lo) | (actual > hi)
        v_hi, v_lo = ff + ctrl.eta / abs(b_hat), ff - ctrl.eta / abs(b_hat)
    mismatch = abs(plant.b - b_hat) * max(hi, -lo)
    report = dict(
        disturbance_bound=bound,
        disturbance_bound_source=source,
        max_abs_disturbance=max_d,
        disturbance_bound_understated=bool(max_d > bound * (1 + 1e-9) + 1e-300),
        authority=plant.authority,
        authority_exceeds_disturbance=bool(plant.authority > bound),
        peak_required_u=_max(np.abs(need)),
        required_exceeds_limit_fraction=float(np.mean(out_worst)),
        peak_required_u_actual=_max(np.abs(actual)),
        actual_exceeds_limit_fraction=float(np.mean(out_actual)),
        undefined_fraction=float(np.mean(undefined)),
        eta_covers_disturbance=bool(ctrl.eta >= bound),
        sign_matches=bool(np.sign(b_hat) == np.sign(plant.b)),
        eta_covers_mismatch=bool(ctrl.eta >= bound + mismatch),
        switching_demand=ctrl.eta / abs(b_hat),
        peak_nominal_control=max(_max(np.abs(v_hi)), _max(np.abs(v_lo))),
        switching_fits=bool(_max(v_hi) <= hi and -_max(-v_lo) >= lo),
    )
    physical = (report["authority_exceeds_disturbance"] and not np.any(out_worst)
                and not np.any(out_actual))
    law = (report["eta_covers_mismatch"] and report["switching_fits"]
           and report["sign_matches"])
    report["feasible"] = bool(physical and law and not undefined.any()
                              and not report["disturbance_bound_understated"])
    report["verdict"] = _verdict(report, plant, ctrl.eta, b_hat, physical, t[undefined])
    return FeasibilityReport(**report)


def _verdict(r: dict, plant: Plant, eta: float, b_hat: float, physical: bool,
             undefined_t: np.ndarray) -> str:
    lines = []
    big_d = r["disturbance_bound"]
    lo, hi = plant.u_min, plant.u_max
    limit = min(hi, -lo)
    limits = f"[{lo:g}, {hi:g}]"
    if not r["authority_exceeds_disturbance"]:
        lines.append(
            f"|b| u_max = {abs(plant.b):g} x {limit:g} = {r['authority']:.4g} <= D = "
            f"{big_d:g}. The actuator cannot cancel the worst-case disturbance, so no "
            "controller can guarantee tracking against it; Theorem 3.1 does not apply.")
    if r["required_exceeds_limit_fraction"] > 0:
        lines.append(
            f"Exact tracking under the worst-case disturbance needs u up to "
            f"{r['peak_required_u']:.4g} in size, outside {limits}, during "
            f"{100 * r['required_exceeds_limit_fraction']:.1f} % of the run.")
    if r["actual_exceeds_limit_fraction"] > 0:
        lines.append(
            f"Even with the actual d(t), exact tracking needs |u| up to "
            f"{r['peak_required_u_actual']:.4g} during "
            f"{100 * r['actual_exceeds_limit_fraction']:.1f} % of the run: tracking errors "
            "there are forced by the limit, not by the controller.")
    if r["disturbance_bound_understated"]:
        lines.append(f"The scenario's d(t) reaches {r['max_abs_disturbance']:.4g} > "
                     f"disturbance_bound D = {big_d:g}: the stated bound is too small.")
    if undefined_t.size:
        lines.append(f"f(y_d, t) is not finite at {undefined_t.size} samples (first at "
                     f"t = {undefined_t[0]:g} s): feasibility cannot be assessed there.")
    if not r["sign_matches"]:
        lines.append(f"b_hat = {b_hat:g} has the opposite sign of b = {plant.b:g}: the law "
                     "pushes the error the wrong way.")
    if not r["eta_covers_disturbance"]:
        lines.append(f"eta = {eta:g} < D = {big_d:g}: Theorem 3.1's condition eta >= D fails.")
    elif not r["eta_covers_mismatch"]:
        lines.append(f"eta = {eta:g} < D + |b - b_hat| max|u| = "
                     f"{big_d + abs(plant.b - b_hat) * max(hi, -lo):.4g}: the estimate's "
                     "error is not covered by the switching gain.")
    if not r["switching_fits"]:
        lines.append(
            f"The law asks for up to {r['peak_nominal_control']:.4g} on the sliding manifold "
            f"(switching eta/|b_hat| = {eta:g}/{abs(b_hat):g} = {r['switching_demand']:.4g}) "
            f"outside {limits}: the input will saturate even when tracking.")
    if r["feasible"]:
        lines.insert(0, f"FEASIBLE: |b| u_max = {r['authority']:.4g} > D = {big_d:g}; exact "
                        f"tracking needs |u| <= {r['peak_required_u']:.4g} within {limits}, "
                        "and the law's conditions hold (eta >= D + |b - b_hat| max|u|, "
                        "switching within the limits).")
    elif not physical:
        lines[0] = "INFEASIBLE: " + lines[0]
    else:
        lines.insert(0, "NOT GUARANTEED: the limits allow tracking, but:")
    return " ".join(lines)
