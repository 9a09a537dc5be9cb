"""Seeded random audit of the feasibility verdict against runs (issue 30, point 1).

Random scenarios (orders 1-3, random b and b_hat error, f linear in the states with a
parameter mismatch, sinusoidal disturbances, input limits that sometimes saturate the
transient, x0 offsets, mu and t_final), plus stressed variants of every FEASIBLE one
(shorter t_final, tighter mu, moved x0). Each is classified with :func:`smcde.feasibility`
and run with :func:`smcde.simulate`; a FEASIBLE verdict *misses* when
max |y - y_d| over t >= t_final / 2 exceeds mu. Only the public API is used.

Run ``python benchmarks/feasibility_audit.py [--count N] [--seed S] [--out FILE.md]``;
it prints the table and writes ``benchmarks/feasibility_audit.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter
from pathlib import Path

import numpy as np

import smcde

__all__ = ["random_scenario", "stressed", "audit", "main"]

SAMPLE_TIMES = (0.001, 0.002)


def random_scenario(rng: np.random.Generator) -> dict:
    """One random scenario as a dict for :func:`smcde.scenario_from_dict`."""
    n = int(rng.integers(1, 4))
    b = float(rng.uniform(0.5, 5.0))
    b_hat = b * (1.0 if rng.random() < 0.4 else float(rng.uniform(0.8, 1.25)))
    coeff = rng.uniform(-2.0, 1.0, n) * (rng.random() < 0.7)
    model = coeff * (1.0 if rng.random() < 0.5 else rng.uniform(0.8, 1.2, n))
    f = " + ".join(f"a{i + 1}*x{i + 1}" for i in range(n))
    amp_d = float(rng.uniform(0.0, 0.5)) * (rng.random() < 0.6)
    amp, w = float(rng.uniform(0.1, 1.0)), float(rng.uniform(0.5, 2.0))
    # a rough need: b u ~ y_d^(n) - f(y_d) + d, on the scale amp w^n + sum |a_i| amp w^(i-1)
    need = (amp * w ** n + sum(abs(a) * amp * w ** i for i, a in enumerate(coeff)) + amp_d) / b
    u_max = float(need * rng.uniform(0.7, 6.0) + rng.uniform(0.05, 0.5))
    u_min = -u_max * float(rng.uniform(0.5, 1.5))
    # y_d = amp sin(w t): derivatives at 0 are amp w^k sin(k pi / 2)
    yd0 = [amp * w ** k * math.sin(k * math.pi / 2) for k in range(n)]
    offset = rng.uniform(-1.0, 1.0, n) * float(rng.choice([0.0, 0.01, 0.1, 0.5]))
    t_final = float(rng.choice([1.0, 1.5, 2.0, 3.0, 4.0]))
    ts = float(rng.choice(SAMPLE_TIMES))
    bound = amp_d + float(np.sum(np.abs(coeff - model))) * 2.0 + abs(b - b_hat) * u_max
    return {
        "plant": {"order": n, "f": f, "b": b, "u_max": u_max, "u_min": u_min,
                  "disturbance": f"{amp_d}*sin(3*t)", "x0": [float(v) for v in
                                                             np.add(yd0, offset)],
                  "params": {f"a{i + 1}": float(a) for i, a in enumerate(coeff)}},
        "reference": {"y_d": f"{amp}*sin({w}*t)", "mu": float(rng.choice(
            [0.002, 0.005, 0.01, 0.02, 0.05]))},
        "controller": {"eta": float(bound * rng.uniform(1.0, 2.5) + rng.uniform(0.05, 1.0)),
                       "k": float(rng.choice([0.0, 1.0, 5.0])),
                       "switching": str(rng.choice(["sign", "sat", "tanh"])),
                       "boundary_layer": float(rng.choice([0.005, 0.02, 0.1])),
                       "compensation": str(rng.choice(["paper", "paper", "none"])),
                       "b_hat": b_hat,
                       "params": {f"a{i + 1}": float(a) for i, a in enumerate(model)}},
        "simulation": {"t_final": t_final, "sample_time": ts},
    }


def saturating_scenario(rng: np.random.Generator) -> dict:
    """A scenario of the issue's kind: an exact model (f = 0, b_hat = b, no disturbance),
    order 1 or 2, the compensator, and an x0 offset that saturates the transient."""
    n = int(rng.integers(1, 3))
    b = float(rng.uniform(0.5, 3.0))
    amp = float(rng.uniform(0.0, 0.3))
    u_max = float(rng.uniform(0.3, 5.0))
    ts = float(rng.choice(SAMPLE_TIMES))
    t_final = round(float(rng.uniform(0.8, 3.0)) / ts) * ts
    yd0 = [amp * math.sin(k * math.pi / 2) for k in range(n)]
    return {
        "plant": {"order": n, "f": "0", "b": b, "u_max": u_max, "u_min": -u_max,
                  "disturbance": "0",
                  "x0": [float(v) for v in np.add(yd0, rng.uniform(-1.0, 1.0, n)
                                                  * float(rng.choice([0.1, 0.3, 1.0])))]},
        "reference": {"y_d": f"{amp}*sin(t)", "mu": float(rng.choice([0.002, 0.005, 0.02]))},
        "controller": {"eta": float(rng.uniform(0.1, 1.0)),
                       "k": float(rng.choice([0.0, 5.0, 20.0])),
                       "switching": str(rng.choice(["sign", "sat"])), "boundary_layer": 0.01,
                       "compensation": "paper"},
        "simulation": {"t_final": t_final, "sample_time": ts},
    }


def stressed(data: dict, rng: np.random.Generator) -> list[dict]:
    """Variants of a scenario: shorter t_final, tighter mu, moved x0 (and all three)."""
    out = []
    ts = data["simulation"]["sample_time"]

    def copy():
        return {k: {kk: (list(vv) if isinstance(vv, list) else dict(vv) if isinstance(vv, dict)
                         else vv) for kk, vv in v.items()} for k, v in data.items()}

    short = copy()
    short["simulation"]["t_final"] = max(ts, round(data["simulation"]["t_final"]
                                                   * float(rng.uniform(0.3, 0.7)) / ts) * ts)
    out.append(short)
    tight = copy()
    tight["reference"]["mu"] = data["reference"]["mu"] * float(rng.uniform(0.2, 0.5))
    out.append(tight)
    moved = copy()
    moved["plant"]["x0"] = [v + float(rng.uniform(-1, 1)) * float(rng.choice([0.2, 0.5, 1.0]))
                            for v in data["plant"]["x0"]]
    out.append(moved)
    every = copy()
    every["simulation"]["t_final"] = short["simulation"]["t_final"]
    every["reference"]["mu"] = tight["reference"]["mu"]
    every["plant"]["x0"] = moved["plant"]["x0"]
    out.append(every)
    return out


def _check(data: dict) -> dict:
    sc = smcde.scenario_from_dict(data)
    rep = smcde.feasibility(sc)
    row = {"classification": rep.classification, "saturates": rep.transient_saturates,
           "tta": rep.predicted_time_to_accuracy, "miss": None, "error": None}
    if rep.classification != "INFEASIBLE":
        try:
            r = smcde.simulate(sc)
        except smcde.SmcdeError as exc:  # e.g. a state limit: the run did not track
            row["error"], row["miss"] = type(exc).__name__, True
            return row
        half = r.t >= r.t[-1] / 2
        row["second_half_error"] = float(np.max(np.abs(r.tracking_error[half])))
        row["miss"] = bool(not row["second_half_error"] <= data["reference"]["mu"])
    return row


def audit(count: int = 200, seed: int = 30, saturating: int | None = None) -> dict:
    """Counts per set and class, and the FEASIBLE misses.

    Sets: ``count`` random scenarios, the stressed variants of each FEASIBLE one, and
    ``saturating`` (default ``count // 4``) scenarios of the issue's kind with their
    stressed variants (every one of them, so that saturated transients are well sampled).
    """
    # one stream per scenario, so that a changed verdict (which decides whether stressed
    # variants are drawn) leaves every other scenario as it was
    saturating = count // 4 if saturating is None else saturating
    counts = {"random": Counter(), "stressed": Counter(), "saturating": Counter()}
    misses = []

    def record(where, i, data, row):
        _count(counts[where], row)
        if row["classification"] == "FEASIBLE" and row["miss"]:
            misses.append((where, i, data, row))

    for i in range(count):
        rng = np.random.default_rng([seed, 0, i])
        data = random_scenario(rng)
        row = _check(data)
        record("random", i, data, row)
        if row["classification"] == "FEASIBLE":
            for variant in stressed(data, rng):
                record("stressed", i, variant, _check(variant))
    for i in range(saturating):
        rng = np.random.default_rng([seed, 1, i])
        data = saturating_scenario(rng)
        record("saturating", i, data, _check(data))
        for variant in stressed(data, rng)[:2]:
            record("saturating", i, variant, _check(variant))
    return {"counts": counts, "misses": misses}


def _count(c: Counter, row: dict) -> None:
    c["total"] += 1
    c[row["classification"]] += 1
    if row["miss"] is not None:
        c[row["classification"] + " miss"] += bool(row["miss"])
    if row["classification"] == "FEASIBLE" and row["saturates"]:
        c["FEASIBLE saturating"] += 1


def table(result: dict) -> str:
    """The counts as a Markdown table."""
    lines = ["| set | scenarios | FEASIBLE | FEASIBLE missing mu | of them saturating | "
             "NOT GUARANTEED | (of them missing mu) | INFEASIBLE |",
             "|---|---|---|---|---|---|---|---|"]
    for name, c in result["counts"].items():
        lines.append(f"| {name} | {c['total']} | {c['FEASIBLE']} | {c['FEASIBLE miss']} | "
                     f"{c['FEASIBLE saturating']} | {c['NOT GUARANTEED']} | "
                     f"{c['NOT GUARANTEED miss']} | {c['INFEASIBLE']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--seed", type=int, default=30)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    result = audit(args.count, args.seed)
    text = table(result)
    print(text)
    for where, i, data, row in result["misses"]:
        print(f"FEASIBLE miss ({where}, scenario {i}): second-half |y - y_d| "
              f"{row.get('second_half_error', math.nan):.4g} > mu {data['reference']['mu']:g}, "
              f"transient saturates: {row['saturates']}, predicted time to accuracy "
              f"{row['tta']}, t_final {data['simulation']['t_final']:g}")
    print(f"{time.perf_counter() - start:.0f} s")
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
