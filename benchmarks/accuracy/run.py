"""The sampled loop's accuracy against the orders the sliding-mode literature gives.

    PYTHONPATH=src nice python benchmarks/accuracy/run.py [--out benchmarks/accuracy]

Plant: the paper's motor (``paper-motor-feasible``: x1'' = 23 u + 10 sin t, y_d = sin t,
c = [10, 1], eta = 10.5) with b_hat = b = 23, compensation ``none`` and the input
limit raised to |u| <= 2, so that the limit is never reached (checked: the saturated
fraction is reported) and the numbers measure the discretisation alone. Controllers:
the sign law (Eq. 14), the boundary layer sat(s / phi) with phi = 0.05, and
super-twisting with its default gains (k1 = 1.5 sqrt(L), k2 = 1.1 L, L = 10). Each runs
with ``controller.discretization`` explicit, implicit (issue 32: skipped, with the
reason, while the scenario refuses the key) and implicit with
``controller.disturbance_estimate = "one-sample"`` (docs/implicit-law.md, section 6a).

Sweeps (t_final = 8 s; every metric over the second half, t >= 4 s, which holds the
extremes |d| = 10 at t = 3 pi / 2 and |d'| = 10 at t = 2 pi):

1. Ts = 1e-4 .. 1e-2 s (7 points), exact full-state measurement;
2. measurement noise eps (``[sensor] measured = "state"``, ``noise_std`` = eps on both
   channels, ``controller.observer = "none"``: the law sees the noisy state) at
   Ts = 1e-4 s, eps = 1e-5 .. 1e-2;
3. a first-order actuator lag ``[actuator] time_constant`` = tau at Ts = 1e-4 s,
   tau = 5e-4 .. 5e-3 s.

Metrics, from the logged run: max |s| with s = c1 e + e' computed from the true state
(x, y_d, lambda; not the controller's s, which is noisy in sweep 2), max |s'| as the
difference quotient (s_{k+1} - s_k) / Ts of that true s, max |y - y_d|, and TV(u) =
sum |u_{k+1} - u_k| over the second half (the whole run's TV is in the JSON). The
log-log slope of each against Ts, eps or tau is a least-squares fit over the sweep.

Last, the baseline the issue quotes: the built-in ``paper-motor`` (as printed, u_max =
0.43) and ``paper-motor-feasible``, the sign law and the layer phi = 0.05, Ts = 1 ms and
5 ms, t_final = 10 s and the scenario's own 20 s: TV(u) over the run, max |y - y_d|
over the second half, the saturated fraction.

results.md is rewritten; the section after the line ``<!-- notes -->`` (the discussion,
written by hand) is kept.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import smcde

HERE = Path(__file__).resolve().parent
T_FINAL = 8.0
SAMPLE_TIMES = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)
NOISES = (1e-5, 1e-4, 1e-3, 1e-2)
LAGS = (5e-4, 1e-3, 2e-3, 5e-3)
FINE_TS = 1e-4
LAYER = 0.05
#: (label, scenario values) of each controller
CONTROLLERS = (
    ("sign", {"controller.law": "smc", "controller.switching": "sign"}),
    ("layer", {"controller.law": "smc", "controller.switching": "sat",
               "controller.boundary_layer": LAYER}),
    ("super-twisting", {"controller.law": "super-twisting",
                        "controller.compensation": "none"}),
)
#: the discretisations compared, and their scenario values
DISCRETIZATION_VALUES = {
    "explicit": {},
    "implicit": {"controller.discretization": "implicit"},
    # docs/implicit-law.md, section 6a
    "implicit + estimate": {"controller.discretization": "implicit",
                            "controller.disturbance_estimate": "one-sample"},
}
DISCRETIZATIONS = tuple(DISCRETIZATION_VALUES)
#: controller label -> why this smcde refused its implicit rows (filled by sweep)
REFUSED: dict[str, str] = {}
METRICS = ("max_s", "max_ds", "max_e", "tv_half", "tv", "saturated")
#: the orders the literature gives: (controller, sweep, metric) -> (slope, source)
THEORY = {
    ("sign", "ts", "max_s"): (1.0, "first-order sliding, |s| = O(Ts) (Utkin 1992)"),
    ("sign", "ts", "max_e"): (1.0, "e' + c1 e = s: |e| <= max|s| / c1"),
    ("sign", "ts", "tv_half"): (-1.0, "a switch of 2 eta / b_hat every sample"),
    ("layer", "ts", "max_s"): (0.0, "|s| <= phi D / eta inside the layer, any small Ts"),
    ("layer", "ts", "max_e"): (0.0, "|e| <= phi / lambda (Slotine & Li 1991, "
                                    "(2 lambda)^i phi / lambda^(n-1), i = 0)"),
    ("super-twisting", "ts", "max_s"): (2.0, "2-sliding, |s| = O(Ts^2) (Levant 1993)"),
    ("super-twisting", "ts", "max_ds"): (1.0, "2-sliding, |s'| = O(Ts) (Levant 1993)"),
    ("super-twisting", "ts", "max_e"): (2.0, "e' + c1 e = s"),
    ("sign", "noise", "max_s"): (1.0, "|s| = O(eps) (Levant 1993)"),
    ("super-twisting", "noise", "max_s"): (1.0, "|s| = O(eps) (Levant 1993)"),
    ("super-twisting", "noise", "max_ds"): (0.5, "|s'| = O(eps^(1/2)) (Levant 1993)"),
    ("sign", "lag", "max_s"): (1.0, "first-order sliding, lag mu: |s| = O(mu) "
                                    "(Levant 2010)"),
    ("super-twisting", "lag", "max_s"): (2.0, "2-sliding, lag mu: |s| = O(mu^2) "
                                              "(Levant 2010)"),
    ("super-twisting", "lag", "max_ds"): (1.0, "2-sliding, lag mu: |s'| = O(mu) "
                                               "(Levant 2010)"),
}


def base_scenario() -> smcde.Scenario:
    return smcde.load_scenario("paper-motor-feasible").with_values({
        "controller.b_hat": 23.0, "controller.compensation": "none", "plant.u_max": 2.0,
        "simulation.t_final": T_FINAL})


def implicit_refusal(scenario: smcde.Scenario) -> str | None:
    """None when this smcde accepts ``controller.discretization = "implicit"``, else the
    one-line reason it gave."""
    try:
        scenario.with_values({"controller.discretization": "implicit"})
    except smcde.ScenarioError as err:
        return str(err).splitlines()[0].split("; known keys")[0]
    return None


def true_sliding(result: smcde.SimulationResult) -> np.ndarray:
    """s = sum c_i (x_i - y_d^(i-1) - lambda_1^(i-1)) from the true state, lambda_1^(i)
    by powers of the auxiliary matrix A of Eq. 11 (written here, not taken from smcde)."""
    ctl = result.problem.scenario.controller
    c, m = np.asarray(ctl.c, dtype=float), np.asarray(ctl.m, dtype=float)
    n = c.shape[0]
    a = np.diag(-m) + np.diag(np.ones(n - 1), 1)
    rows = np.array([np.linalg.matrix_power(a, i)[0] for i in range(n)])
    e = result.x - result.reference[:, :n] - result.lambda_ @ rows.T
    return e @ c


def measure(scenario: smcde.Scenario) -> dict[str, float]:
    result = smcde.simulate(scenario)
    metrics = smcde.compute_metrics(result)
    s = true_sliding(result)
    ts = float(scenario.simulation.sample_time)
    half = result.t >= T_FINAL / 2
    ds = np.diff(s) / ts
    u = result.u[half]
    return {"max_s": float(np.max(np.abs(s[half]))),
            "max_ds": float(np.max(np.abs(ds[half[:-1]]))),
            "max_e": float(metrics.max_abs_tracking_error_second_half),
            "tv_half": float(np.sum(np.abs(np.diff(u)))),
            "tv": float(metrics.control_total_variation),
            "saturated": float(metrics.saturated_fraction)}


def slope(xs, ys) -> float:
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    keep = ys > 0
    if keep.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(xs[keep]), np.log(ys[keep]), 1)[0])


def sweep(base: smcde.Scenario, name: str, refusal: str | None) -> dict:
    """Every controller x discretisation over one sweep: {label: {disc: rows}}."""
    if name == "ts":
        points = [({"simulation.sample_time": ts}, ts) for ts in SAMPLE_TIMES]
    elif name == "noise":
        points = [({"simulation.sample_time": FINE_TS, "sensor.measured": "state",
                    "sensor.noise_std": eps, "controller.observer": "none"}, eps)
                  for eps in NOISES]
    else:
        points = [({"simulation.sample_time": FINE_TS, "actuator.time_constant": tau}, tau)
                  for tau in LAGS]
    out: dict = {}
    for label, values in CONTROLLERS:
        out[label] = {}
        for disc in DISCRETIZATIONS:
            if disc != "explicit" and refusal is not None:
                out[label][disc] = None
                continue
            extra = DISCRETIZATION_VALUES[disc]
            rows = []
            try:
                for point, x in points:
                    row = measure(base.with_values({**values, **point, **extra}))
                    row["x"] = x
                    rows.append(row)
            except smcde.ScenarioError as err:  # e.g. implicit refused for one switching
                if disc == "explicit":
                    raise
                REFUSED[label] = str(err).splitlines()[0]
                print(f"{label}, implicit skipped: {REFUSED[label]}", file=sys.stderr)
                rows = None
            out[label][disc] = rows
    return out


LAG_CHECK = 2e-3
LAG_CHECK_TS = (1e-4, 2e-4, 5e-4, 1e-3)


def lag_against_ts(base: smcde.Scenario) -> list[dict]:
    """The sign law with the lag tau = LAG_CHECK against Ts: which of the two sets its
    band."""
    rows = []
    for ts in LAG_CHECK_TS:
        row = measure(base.with_values({**dict(CONTROLLERS)["sign"],
                                        "simulation.sample_time": ts,
                                        "actuator.time_constant": LAG_CHECK}))
        row["x"] = ts
        rows.append(row)
    return rows


def baseline() -> list[dict]:
    """The numbers the issue quotes, on the built-in scenarios as they are."""
    rows = []
    for name in ("paper-motor", "paper-motor-feasible"):
        scenario = smcde.load_scenario(name)
        for t_final in (10.0, float(scenario.simulation.t_final)):
            for switching in ("sign", "sat"):
                for ts in (1e-3, 5e-3):
                    run = scenario.with_values({"simulation.sample_time": ts,
                                                "simulation.t_final": t_final,
                                                "controller.switching": switching})
                    result = smcde.simulate(run)
                    metrics = smcde.compute_metrics(result)
                    rows.append({
                        "scenario": name, "t_final": t_final, "ts": ts,
                        "switching": switching if switching == "sign" else
                        f"sat, phi = {run.controller.boundary_layer:g}",
                        "b_hat": float(result.b_hat),
                        "tv": float(metrics.control_total_variation),
                        "max_e": float(metrics.max_abs_tracking_error_second_half),
                        "saturated": float(metrics.saturated_fraction)})
    return rows


def fmt(v: float) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.3g}"


SWEEP_TITLES = {"ts": ("Ts [s]", "exact measurement, against Ts"),
                "noise": ("eps", f"measurement noise eps on both states, Ts = {FINE_TS:g} s"),
                "lag": ("tau [s]", f"actuator lag tau, Ts = {FINE_TS:g} s")}
METRIC_NAMES = {"max_s": "max |s|", "max_ds": "max |s'|", "max_e": "max |y - y_d|",
                "tv_half": "TV(u)", "tv": "TV(u), whole run", "saturated": "saturated"}


def cell(text: str) -> str:
    """A Markdown table cell: | escaped."""
    return text.replace("|", "\\|")


def decade_slopes(rows: list[dict], metric: str) -> tuple[float, float, float]:
    """The fitted slope over every point, over the lowest decade and the highest."""
    xs = np.array([r["x"] for r in rows])
    ys = np.array([r[metric] for r in rows])
    low, high = xs <= 10.0 * xs.min() * (1 + 1e-9), xs >= xs.max() / 10.0 * (1 - 1e-9)
    return slope(xs, ys), slope(xs[low], ys[low]), slope(xs[high], ys[high])


def slopes_table(data: dict, refusal: str | None) -> list[str]:
    lines = ["| controller | sweep | metric | discretisation | measured slope: all points "
             "| lowest decade | highest decade | theory | source of the theory |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (label, name, metric), (theory, source) in THEORY.items():
        for disc in DISCRETIZATIONS:
            rows = data[name][label][disc]
            if rows is None:
                measured = "skipped (see above) | | "
            else:
                measured = " | ".join(fmt(v) for v in decade_slopes(rows, metric))
            lines.append(f"| {label} | {name} | {cell(METRIC_NAMES[metric])} | {disc} | "
                         f"{measured} | {theory:g} | {cell(source)} |")
    return lines


def layer_bounds(data: dict) -> list[str]:
    """The boundary layer's measured max |s| and max |e| against its bounds."""
    scenario = base_scenario()
    ctl = scenario.controller
    lam = ctl.c[0]  # s = (d/dt + lambda) e for n = 2, c = [lambda, 1]
    bound_s = LAYER * scenario.plant.disturbance_bound / ctl.eta
    bound_e = LAYER / lam
    rows = data["ts"]["layer"]["explicit"]
    lines = ["", f"Boundary layer phi = {LAYER:g}, lambda = c_1 = {lam:g}: the bounds "
             f"|s| <= phi D / eta = {bound_s:.4g} and |e| <= phi / lambda = {bound_e:.4g} "
             "((2 lambda)^i phi / lambda^(n-1), i = 0, n = 2); eta Ts / phi (the explicit "
             "layer is stable below 2) per Ts:", "",
             "| Ts [s] | eta Ts / phi | max \\|s\\| | max \\|s\\| / bound | max \\|e\\| "
             "| max \\|e\\| / bound |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['x']:g} | {ctl.eta * r['x'] / LAYER:.3g} | {fmt(r['max_s'])} | "
                     f"{r['max_s'] / bound_s:.3f} | {fmt(r['max_e'])} | "
                     f"{r['max_e'] / bound_e:.3f} |")
    return lines


def sweep_tables(data: dict) -> list[str]:
    lines: list[str] = []
    for name, (xlabel, title) in SWEEP_TITLES.items():
        lines += ["", f"### {title}", ""]
        for label, _ in CONTROLLERS:
            for disc in DISCRETIZATIONS:
                rows = data[name][label][disc]
                if rows is None:
                    lines.append(f"{label}, {disc}: skipped (see above).")
                    lines.append("")
                    continue
                lines += [f"{label}, {disc}:", "",
                          f"| {xlabel} | " + " | ".join(cell(METRIC_NAMES[m]) for m in METRICS)
                          + " |", "|---" * (len(METRICS) + 1) + "|"]
                for r in rows:
                    lines.append(f"| {r['x']:g} | " + " | ".join(
                        fmt(r[m]) if m != "saturated" else f"{100 * r[m]:.1f} %"
                        for m in METRICS) + " |")
                xs = [r["x"] for r in rows]
                slopes = ", ".join(f"{METRIC_NAMES[m]} {fmt(slope(xs, [r[m] for r in rows]))}"
                                   for m in ("max_s", "max_ds", "max_e", "tv_half"))
                lines += ["", f"log-log slopes: {slopes}.", ""]
    return lines


def figure(data: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("ts", "max_s"), ("ts", "max_e"), ("ts", "tv_half"),
              ("noise", "max_s"), ("noise", "max_ds"), ("lag", "max_s"))
    fig, axes = plt.subplots(2, 3, figsize=(10.5, 6.0))
    styles = {"sign": "o-", "layer": "s-", "super-twisting": "^-"}
    for ax, (name, metric) in zip(axes.flat, panels):
        for label, _ in CONTROLLERS:
            for disc in DISCRETIZATIONS:
                rows = data[name][label][disc]
                if rows is None:
                    continue
                ax.loglog([r["x"] for r in rows], [r[metric] for r in rows],
                          styles[label] if disc == "explicit" else
                          styles[label][0] + ("--" if disc == "implicit" else ":"),
                          ms=4, label=f"{label} ({disc})")
        ax.set_xlabel(SWEEP_TITLES[name][0])
        ax.set_title(f"{METRIC_NAMES[metric]}, second half", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def report(data: dict, lag_rows: list[dict], base_rows: list[dict], refusal: str | None,
           seconds: float, notes: str) -> str:
    saturated = max(r["saturated"] for sweep_data in data.values()
                    for per in sweep_data.values() for rows in per.values() if rows
                    for r in rows)
    lines = ["# Accuracy benchmark", "",
             f"Generated by `python benchmarks/accuracy/run.py` with smcde "
             f"{smcde.__version__} in {seconds:.0f} s. Plant: paper-motor-feasible with "
             f"b_hat = b = 23, compensation none, |u| <= 2 (largest saturated fraction over "
             f"every run: {100 * saturated:.2f} %), t_final = {T_FINAL:g} s; metrics over "
             f"t >= {T_FINAL / 2:g} s, s from the true state. The figure is "
             "`accuracy.png`.", ""]
    if refusal is None:
        lines.append("The implicit discretisation ran (controller.discretization = "
                     "\"implicit\" accepted).")
    else:
        lines.append("The implicit rows are skipped: this smcde refuses the key "
                     f"(`{refusal}`).")
    lines += [f"The implicit rows of {label} are skipped: `{why}`." for label, why in
              REFUSED.items() if refusal is None]
    lines += ["", "## Measured orders beside the theory", ""] + slopes_table(data, refusal)
    lines += layer_bounds(data)
    lines += ["", "## The sweeps"] + sweep_tables(data)
    lines += ["", f"### the sign law (explicit) with the lag tau = {LAG_CHECK:g} s, against Ts",
              "", "| Ts [s] | max \\|s\\| | max \\|y - y_d\\| | TV(u) |", "|---|---|---|---|"]
    lines += [f"| {r['x']:g} | {fmt(r['max_s'])} | {fmt(r['max_e'])} | {fmt(r['tv_half'])} |"
              for r in lag_rows]
    lines += ["", "log-log slope of max \\|s\\| against Ts at this lag: "
              f"{fmt(slope([r['x'] for r in lag_rows], [r['max_s'] for r in lag_rows]))}."]
    lines += ["", "## Baseline of the issue (built-in scenarios as they are)", "",
              "| scenario | t_final [s] | Ts [s] | switching | b_hat | TV(u) | "
              "max \\|y - y_d\\|, 2nd half | saturated |", "|---|---|---|---|---|---|---|---|"]
    for r in base_rows:
        lines.append(f"| {r['scenario']} | {r['t_final']:g} | {r['ts']:g} | {r['switching']} "
                     f"| {r['b_hat']:.6g} | {r['tv']:.4g} | {r['max_e']:.3g} | "
                     f"{100 * r['saturated']:.1f} % |")
    lines += ["", "<!-- notes -->"]
    return "\n".join(lines) + "\n" + notes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    base = base_scenario()
    refusal = implicit_refusal(base)
    if refusal is not None:
        print(f"implicit rows skipped: {refusal}", file=sys.stderr)
    data = {name: sweep(base, name, refusal) for name in SWEEP_TITLES}
    lag_rows = lag_against_ts(base)
    base_rows = baseline()
    seconds = time.perf_counter() - start
    args.out.mkdir(parents=True, exist_ok=True)
    old = args.out / "results.md"
    notes = ""
    if old.exists() and "<!-- notes -->" in old.read_text():
        notes = old.read_text().split("<!-- notes -->", 1)[1].lstrip("\n")
    (args.out / "results.json").write_text(json.dumps(
        {"sweeps": data, "lag_against_ts": lag_rows, "baseline": base_rows,
         "implicit_refused": refusal, "implicit_refused_per_controller": REFUSED,
         "seconds": seconds}, indent=1) + "\n")
    old.write_text(report(data, lag_rows, base_rows, refusal, seconds, notes))
    figure(data, args.out / "accuracy.png")
    print(f"wrote {old} in {seconds:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
