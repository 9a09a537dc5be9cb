"""Defaults that follow the plant's scale, shown on plants in SI units (issue 28, point 3).

    python benchmarks/scale/run.py [--out benchmarks/scale/results.md]

For each scenario of ``scenarios/`` (a maglev in metres and amperes, a quadrotor's
altitude loop with a thrust-only actuator and a 0.1 m barometer), none of which writes a
boundary layer, a tune weight or a divergence limit, this script reports what the
defaults give, beside what the absolute defaults of before gave on the same plant:

* the boundary layer: max(min(0.05, c_1 mu), 5 sigma_s) now, max(0.05, 5 sigma_s) before
  (sigma_s the Kalman filter's stationary standard deviation of s), and the second-half
  error max |y - y_d| each gives;
* ``simulation.state_limit``: 1e6 x the signals' scale now, 1e6 before;
* tune's cost: ISE / ISE_0 + TV / TV_0 (normalised by the untuned run's) now, ISE +
  1e-4 TV before; the share of ISE in the untuned cost, and the second-half error and
  TV(u) before and after tuning with each, plus the difference between what tune
  reported and what re-simulating its tuned scenario gives.

Every number is computed in the run.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

import smcde
from smcde.control.noise_layer import LAYER_FACTOR
from smcde.studies.tune import tune

HERE = Path(__file__).resolve().parent
#: the unscaled weights of before: the cost ISE + 1e-4 TV
OLD_WEIGHTS = {"tune.weight_ise": 1.0, "tune.weight_tv": 1e-4}


def _terms(sc: smcde.Scenario) -> dict[str, float]:
    """Second-half max |y - y_d|, ISE and TV(u) of one run, computed here."""
    r = smcde.simulate(sc)
    e = r.y - r.y_d
    half = r.t >= sc.simulation.t_final / 2
    return {"second_half": float(np.max(np.abs(e[half]))),
            "ise": float(np.sum(e ** 2) * sc.simulation.sample_time),
            "tv": float(np.sum(np.abs(np.diff(r.u))))}


def _with_layer(sc: smcde.Scenario, phi: float, feedforward: bool) -> smcde.Scenario:
    """``sc`` with the layer written; the Kalman filter's d_hat in the law as resolved
    (a written layer turns the default feedforward off)."""
    raw = copy.deepcopy(sc.raw)
    raw["controller"]["boundary_layer"] = phi
    raw["controller"]["disturbance_feedforward"] = feedforward
    return smcde.scenario_from_dict(raw, source=f"{sc.name} with boundary_layer {phi:g}")


def _tuned(sc: smcde.Scenario, label: str) -> dict[str, float | str]:
    result = tune(sc, workers=1)
    after = _terms(result.scenario)
    return {"cost": label, "second_half_before": float(result.initial_second_half[0]),
            "second_half_after": float(result.second_half[0]),
            "resimulated_second_half": after["second_half"],
            "reported_vs_resimulated": abs(after["second_half"] -
                                           float(result.second_half[0])),
            "tv_after": after["tv"], "kept_untuned": bool(result.kept_untuned)}


def measure(path: Path) -> dict:
    sc = smcde.load_scenario(str(path))
    problem = smcde.resolve(sc)
    rule = problem.observer.gain_sources.get("boundary_layer", "")
    phi = float(problem.scenario.controller.boundary_layer)
    sigma = float(rule.split("sigma_s = ")[1].split()[0]) if "sigma_s = " in rule else 0.0
    old_phi = max(0.05, LAYER_FACTOR * sigma)
    feedforward = bool(problem.scenario.controller.disturbance_feedforward)
    now, before = _terms(sc), _terms(_with_layer(sc, old_phi, feedforward))
    ise, tv = now["ise"], now["tv"]
    old = sc.with_values(OLD_WEIGHTS)
    return {
        "name": sc.name, "mu": float(sc.reference.mu),
        "layer": {"now": phi, "before": old_phi, "rule": rule,
                  "second_half_now": now["second_half"],
                  "second_half_before": before["second_half"]},
        "state_limit": {"now": float(sc.simulation.state_limit), "before": 1e6},
        "untuned": now,
        "ise_share": {"now": 0.5, "before": ise / (ise + 1e-4 * tv)},
        "tune": [_tuned(sc, "normalised (now)"), _tuned(old, "ISE + 1e-4 TV (before)")],
    }


def render(rows: list[dict]) -> str:
    out = ["# Defaults that follow the plant's scale", "",
           "Produced by `python benchmarks/scale/run.py`; every number computed in that run. "
           "Neither scenario writes a boundary layer, a tune weight or a divergence limit.",
           ""]
    for r in rows:
        lay, lim = r["layer"], r["state_limit"]
        out += [f"## {r['name']} (mu = {r['mu']:.3g})", "",
                "| default | now | before |", "|---|---|---|",
                f"| boundary layer | {lay['now']:.4g} | {lay['before']:.4g} |",
                f"| second-half max \\|e\\| with it | {lay['second_half_now']:.3e} | "
                f"{lay['second_half_before']:.3e} |",
                f"| simulation.state_limit | {lim['now']:.4g} | {lim['before']:.4g} |",
                f"| ISE's share of the untuned cost | {100 * r['ise_share']['now']:.1f} % | "
                f"{100 * r['ise_share']['before']:.4f} % |", "",
                f"The layer's rule: {lay['rule']}.", "",
                "| tune cost | second half before | after | re-simulated | \\|reported - "
                "re-simulated\\| | TV(u) before | after | kept untuned |",
                "|---|---|---|---|---|---|---|---|"]
        for t in r["tune"]:
            out.append(f"| {t['cost']} | {t['second_half_before']:.3e} | "
                       f"{t['second_half_after']:.3e} | {t['resimulated_second_half']:.3e} | "
                       f"{t['reported_vs_resimulated']:.1e} | {r['untuned']['tv']:.4g} | "
                       f"{t['tv_after']:.4g} | {t['kept_untuned']} |")
        share = 100 * r["ise_share"]["before"]
        out += ["", f"With the weights of before the untuned cost was {share:.4g} % ISE and "
                f"{100 - share:.4g} % TV(u); normalised, each term is half of it. The "
                "tuned gains' second-half error, re-simulated from the tuned scenario, "
                "differs from what tune reported by the amounts in the table.", ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "results.md")
    args = parser.parse_args(argv)
    rows = [measure(p) for p in sorted((HERE / "scenarios").glob("*.toml"))]
    (HERE / "results.json").write_text(json.dumps(rows, indent=2) + "\n")
    text = render(rows)
    args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
