"""Chen-Ge-Ren with and without the rho term in the law, on the paper's motor.

    python benchmarks/chen_ge_ren_rho.py [--t-final 20]

smcde's ``chen-ge-ren`` compensation cancels only kappa xi in the law
(v = (M_eq - eta sw(sigma) - k sigma - kappa xi) / b_hat, smcde.control.laws). The
recipe of Chen, Ge & Ren's proof also cancels rho xi: v gains -(kappa + rho) xi / b_hat.
This script runs both on ``paper-motor`` (b_hat = 23, the estimate the scenario finds)
with the same sampled loop: the controller sample written here from the update rules
of smcde.control.laws (rho_k of the law is the rho of the previous xi update, the only
one known before u_k), the plant stepped by the simulation's own RK4 step
(smcde.engine.integrate.rk4_hold). Without the rho term the loop must equal
``smcde.simulate`` bit for bit (checked, so the comparison is of the law alone). It
prints, for each: whether the run stayed finite, max |xi|, and max |y - y_d| over the
second half (the criterion of ``smcde compensation``). The numbers are computed here.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

import smcde
from smcde.engine.inputs import loop_inputs
from smcde.engine.integrate import rk4_hold
from smcde.scenario.program import CONST, evaluate


def run(problem, with_rho: str | None) -> dict:
    """The sampled loop of smc + chen-ge-ren, with or without -rho xi / b_hat in v.

    ``with_rho``: None (kappa xi only, as smcde), ``"previous"`` (rho_k of the law = the
    rho of the last xi update, computed with the xi before it) or ``"current"`` (the
    last deficit and sigma over the current xi_k^2)."""
    sc, g = problem.scenario, problem.controller.gains
    ctl = sc.controller
    n, ts = problem.order, problem.sample_time
    c, eta, k_gain = np.array(ctl.c, float), float(ctl.eta), float(ctl.k)
    b_hat, lo, hi = problem.controller.b_hat, problem.plant.u_min, problem.plant.u_max
    kappa, threshold = g["aux_gain"], g["aux_threshold"]
    assert ctl.law == "smc" and ctl.switching == "sign" and problem.substeps >= 1
    sh, va = loop_inputs(problem)
    steps, h = sh.substeps, ts / sh.substeps
    is_const = sh.code.shape[0] == 1 and sh.code[0, 0] == CONST
    f_const = sh.consts[sh.code[0, 1]] if is_const else 0.0
    stack = np.empty(sh.code.shape[0] + 1)
    scratch = [np.empty(n) for _ in range(5)]
    x, xi, rho_law, last = va.x0[0].copy(), 0.0, 0.0, (0.0, 0.0)
    count = len(problem.t)
    xs, us, xis = np.empty((count, n)), np.empty(count), np.empty(count)
    for step in range(count):
        t, yd = step * ts, problem.yd[step]
        xs[step], xis[step] = x, xi
        f_hat = f_const if is_const else evaluate(sh.code, sh.consts, x, t, va.p_hat[0], stack)
        e = x - yd[:n]  # lambda = 0 under chen-ge-ren
        s = float(np.sum(c * e))
        m_eq = -float(np.sum(c[:-1] * e[1:])) + yd[n] - f_hat
        sigma = s - xi
        sw = 1.0 if sigma > 0 else (-1.0 if sigma < 0 else 0.0)
        if with_rho == "current":
            sigma_last, dv_last = last
            rho_law = ((abs(sigma_last * dv_last) + 0.5 * dv_last * dv_last) / (xi * xi)
                       if abs(xi) >= threshold else 0.0)
        decay = (kappa + rho_law) if with_rho else kappa
        v = (m_eq - eta * sw - k_gain * sigma - decay * xi) / b_hat
        u = min(max(v, lo), hi)
        dv = b_hat * (u - v)
        rho = (abs(sigma * dv) + 0.5 * dv * dv) / (xi * xi) if abs(xi) >= threshold else 0.0
        xi = (xi + ts * dv) / (1.0 + ts * (kappa + rho))
        rho_law, last = rho, (sigma, dv)
        us[step] = u
        if not (math.isfinite(v) and math.isfinite(xi) and np.all(np.abs(x) < 1e6)):
            return {"finite": False, "stopped_at": t}
        if step < count - 1:
            rk4_hold(x, va.b[0] * u, sh.d_fine, 2 * step * steps, va.d_scale[0], steps, h,
                     t, sh.code, sh.consts, va.p_true[0], is_const, f_const, stack, *scratch)
    half = problem.t >= problem.t[-1] / 2
    return {"finite": True, "x": xs, "u": us,
            "max_abs_xi": float(np.max(np.abs(xis))),
            "criterion": float(np.max(np.abs(xs[half, 0] - problem.yd[half, 0])))}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=20.0)
    args = parser.parse_args(argv)
    sc = smcde.load_scenario("paper-motor").with_values({
        "controller.compensation": "chen-ge-ren", "controller.b_hat": 23.0,
        "simulation.t_final": args.t_final})
    problem = smcde.resolve(sc)
    shipped = smcde.simulate(problem)
    without = run(problem, None)
    same = bool(np.array_equal(without["x"], shipped.x) and
                np.array_equal(without["u"], shipped.u))
    out = {"t_final": args.t_final, "loop_equals_simulate": same}
    for name, r in (("kappa_only", without),
                    ("kappa_plus_rho_previous", run(problem, "previous")),
                    ("kappa_plus_rho_current", run(problem, "current"))):
        out[name] = {k: v for k, v in r.items() if k not in ("x", "u")}
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
