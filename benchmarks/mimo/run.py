"""Many inputs: the coupled loop against decoupled loops and no compensation, and its speed.

    python benchmarks/mimo/run.py [--out benchmarks/mimo/results.md] [--rounds 5]

On the two-link arm (``arm.toml``, the plant's link 2 carrying a payload, 1.3 kg against
the controller's 1 kg) and the quadrotor's attitude (``quadrotor.toml``) it runs three
loops of docs/many-inputs.md:

- **coupled**: the loop as written, B_hat(x_k) v = w with B_hat's off-diagonal entries,
  lambda_i driven by (B_hat Delta u)_i;
- **decoupled**: ``controller.b_hat`` the diagonal of ``plant.b`` (the off-diagonal
  entries written as 0): m single-input loops, v_i = w_i / b_hat_ii, lambda_i driven by
  b_hat_ii Delta u_i (f_hat is unchanged);
- **no compensation**: the coupled B_hat, ``controller.compensation = "none"`` (lambda = 0).

and reports per channel max |y_i - y_d_i| over the second half and over the run, the time
to accuracy, and per input TV(u_j) and the fraction of samples saturated; the coupling's
effect is the ratio of each loop's second-half error to the coupled loop's.

Speed, timed alternately in rounds (the medians kept): the arm's run per sample
(``smcde.simulate`` of the resolved problem) against the single-input paper motor's
(the loop of ``benchmarks/run.py``) and against ``arm_loop.c``, the same arm written by
hand in C and compiled here with gcc -O2; the paper motor against its C loop
(``benchmarks/reference_loop.c``) in the same rounds. Every number is computed in the
run; targets are reported as ratios, never asserted.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.util
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import smcde
from smcde.engine.channels_simulate import channels_metrics
from smcde.errors import SimulationError
from smcde.model.channels import resolve_channels

HERE = Path(__file__).resolve().parent
#: the arm's payload: the plant's link 2 is 1.3 kg, the controller's model 1 kg
PAYLOAD = {"plant.params.m2": 1.3, "controller.params": {"m2": 1.0}}
SCENARIOS = {"two-link arm, payload on link 2": (HERE / "arm.toml", PAYLOAD),
             "quadrotor attitude": (HERE / "quadrotor.toml", {})}
LOOPS = ("coupled", "decoupled", "no compensation")


def _single_input_benchmark():
    """benchmarks/run.py as a module: the paper motor scenario and its C reference."""
    sys.path.insert(0, str(HERE.parent))
    spec = importlib.util.spec_from_file_location("smcde_benchmark", HERE.parent / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def variants(scenario) -> dict:
    """The three loops of one scenario (``LOOPS``)."""
    m = scenario.outputs
    diagonal = [[scenario.b[i][j] if i == j else "0" for j in range(m)] for i in range(m)]
    return {"coupled": scenario,
            "decoupled": scenario.with_values({"controller.b_hat": diagonal}),
            "no compensation": scenario.with_values({"controller.compensation": "none"})}


def run_loop(scenario) -> dict:
    """Metrics of one loop, or how it failed."""
    try:
        result = smcde.simulate(scenario)
    except SimulationError as error:
        return {"failed": str(error)}
    metrics = channels_metrics(result)
    return {"channels": [
        {"max_error_second_half": c.max_abs_tracking_error_second_half,
         "max_error": c.max_abs_tracking_error,
         "time_to_accuracy": c.time_to_accuracy,
         "total_variation_u": c.control_total_variation,
         "saturated_fraction": c.saturated_fraction} for c in metrics.channels]}


def comparison() -> dict:
    out = {}
    for label, (path, changes) in SCENARIOS.items():
        sc = smcde.load_scenario(path)
        if changes:
            sc = sc.with_values(changes)
        loops = {name: run_loop(v) for name, v in variants(sc).items()}
        coupled = loops["coupled"].get("channels")
        for row in loops.values():
            if coupled and "channels" in row:
                row["error_ratio_to_coupled"] = [
                    c["max_error_second_half"] / r["max_error_second_half"]
                    for c, r in zip(row["channels"], coupled)]
        out[label] = {"scenario": sc.name, "file": path.name, "changes": changes,
                      "t_final": float(sc.simulation.t_final),
                      "u_max": list(sc.u_max), "loops": loops}
        print(f"{label}: done", file=sys.stderr)
    return out


# --- speed --------------------------------------------------------------------------------

def arm_c_reference(problem):
    """Compile arm_loop.c with gcc -O2; returns (a call of one run, the logged x)."""
    build = Path(tempfile.mkdtemp(prefix="smcde-mimo-bench-"))
    lib = build / "libarm.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib),
                    str(HERE / "arm_loop.c"), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    sc = problem.scenario
    names = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g")
    index = {name: problem.parameters.index(name) for name in names}
    p = np.array([problem.p_true[index[k]] for k in names])
    p_hat = np.array([problem.p_hat[index[k]] for k in names])
    row = problem.row
    if list(sc.u_min) != [-u for u in sc.u_max]:
        raise SystemExit("arm_loop.c takes symmetric limits")
    arrays = [p, p_hat, np.array(sc.u_max, float), np.array([c[0] for c in sc.c]),
              np.array(sc.m, float).ravel(), row.eta, row.k, row.phi,
              np.ascontiguousarray(row.phi_m).ravel(), np.ascontiguousarray(row.gamma).ravel()]
    arrays = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    count = len(problem.t)
    out_x, out_lam, out_sig = np.empty((count, 4)), np.empty((count, 4)), np.empty((10, count))
    ptr = ctypes.POINTER(ctypes.c_double)
    dll.run_arm.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_double] + [ptr] * 13
    args = (count, problem.substeps, problem.sample_time,
            *(a.ctypes.data_as(ptr) for a in (*arrays, out_x, out_lam, out_sig)))
    dll.run_arm(*args)
    return (lambda: dll.run_arm(*args)), out_x, out_sig


def speed(rounds: int, runs: int) -> dict:
    bench = _single_input_benchmark()
    sc = smcde.load_scenario(HERE / "arm.toml").with_values(PAYLOAD)
    arm = resolve_channels(sc)
    motor = smcde.resolve(bench.scenario())
    arm_result, motor_result = smcde.simulate(arm), smcde.simulate(motor)  # warm-up
    run_arm_c, c_x, c_sig = arm_c_reference(arm)
    run_motor_c, motor_c_final = bench.c_reference()
    times = {"arm_smcde": [], "arm_c": [], "motor_smcde": [], "motor_c": []}
    calls = {"arm_smcde": lambda: smcde.simulate(arm), "arm_c": run_arm_c,
             "motor_smcde": lambda: smcde.simulate(motor), "motor_c": run_motor_c}
    for _ in range(rounds):  # alternately: a change of the machine's load slows all alike
        for key, call in calls.items():
            times[key].append(bench.median_time(call, runs))
    med = {key: statistics.median(v) for key, v in times.items()}
    # the interpreter's work per sample: the controller's programs (definitions at p_hat,
    # f_hat, B_hat) once, the plant's (definitions, f, B) at each of the 4 RK4 stages
    d, m = arm.config.definitions, arm.outputs

    def per_sample(starts) -> int:
        length = np.diff(starts)
        controller_ops = int(length[:d + m].sum() + length[d + m + m * m:].sum())
        plant_ops = int(length[:d + m + m * m].sum())
        return controller_ops + 4 * arm.substeps * plant_ops
    instructions = per_sample(arm.config.fused_starts)  # what the loop runs
    unfused = per_sample(arm.config.starts)
    arm_samples, motor_samples = len(arm.t), len(motor.t)
    per = {"arm_smcde": med["arm_smcde"] / arm_samples, "arm_c": med["arm_c"] / arm_samples,
           "motor_smcde": med["motor_smcde"] / motor_samples,
           "motor_c": med["motor_c"] / motor_samples}
    return {
        "rounds": rounds, "runs_per_round": runs,
        "arm_samples": arm_samples, "arm_substeps": arm.substeps,
        "motor_samples": motor_samples, "motor_substeps": motor.substeps,
        "per_sample_s": per,
        "arm_vs_motor_per_sample": per["arm_smcde"] / per["motor_smcde"],
        "arm_instructions_per_sample": instructions,
        "arm_unfused_instructions_per_sample": unfused,
        "arm_ns_per_instruction": 1e9 * per["arm_smcde"] / instructions,
        "arm_vs_c": med["arm_smcde"] / med["arm_c"],
        "motor_vs_c": med["motor_smcde"] / med["motor_c"],
        "arm_c_vs_motor_c_per_sample": per["arm_c"] / per["motor_c"],
        "arm_max_state_difference_vs_c": float(np.max(np.abs(arm_result.x - c_x))),
        "arm_max_u_difference_vs_c": float(np.max(np.abs(arm_result.u - c_sig[6:8].T))),
        "motor_final_state_difference_vs_c": float(np.max(np.abs(motor_result.x[-1]
                                                                 - motor_c_final))),
        "load_average": bench.load_average(), "machine": bench.machine(),
    }


# --- the page -----------------------------------------------------------------------------

def _g(value, digits: int = 2) -> str:
    if value is None:
        return "never"
    return f"{value:.{digits}g}" if math.isfinite(value) else "diverged"


def _load(value) -> str:
    return "unknown" if value is None else f"{value:.2f}"


def _coupling_sentence(loops: dict) -> str:
    """What ignoring B_hat's off-diagonal entries, and Eq. 11, did to the second half."""
    parts = []
    for name, what in (("decoupled", "Ignoring B_hat's off-diagonal entries"),
                       ("no compensation", "Leaving out Eq. 11")):
        row = loops[name]
        if "failed" in row:
            parts.append(f"{what} makes the run fail.")
            continue
        ratios = row.get("error_ratio_to_coupled")
        if not ratios:
            continue
        lo, hi = min(ratios), max(ratios)
        span = f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"
        settled = sum(c["time_to_accuracy"] is not None for c in row["channels"])
        parts.append(f"{what} multiplies the second-half error by {span} (the channels"
                     f" within mu at the end: {settled} of {len(ratios)}).")
    return " ".join(parts)


def render(data: dict, seconds: float) -> str:
    lines = ["# Many inputs: coupled, decoupled and uncompensated loops", "",
             f"Generated by `python benchmarks/mimo/run.py` with smcde {smcde.__version__} "
             f"in {seconds:.0f} s. **coupled**: B_hat(x_k) v = w with B_hat's off-diagonal "
             "entries, lambda_i driven by (B_hat Delta u)_i; **decoupled**: "
             "`controller.b_hat` the diagonal of `plant.b` (m single-input loops); **no "
             "compensation**: the coupled B_hat, `controller.compensation = \"none\"`. "
             "Errors in rad, TV(u) in N m, the saturated fraction is the share of samples "
             "with v_j outside its limits; *ratio* is the loop's second-half error over the "
             "coupled loop's, per channel."]
    for label, block in data["comparison"].items():
        m = len(block["u_max"])
        change = ", ".join(f"`{k} = {v}`" for k, v in block["changes"].items())
        lines += ["", f"## {label}", "",
                  f"`{block['file']}`{', ' + change if change else ''}; "
                  f"t_final = {block['t_final']:g} s, torque limits "
                  f"{', '.join(f'{u:g}' for u in block['u_max'])} N m.", "",
                  "| loop | " + " | ".join(
                      f"ch {i + 1}: max err, 2nd half | ch {i + 1}: ratio | "
                      f"ch {i + 1}: max err | ch {i + 1}: within mu from"
                      for i in range(m)) + " |",
                  "|---|" + "---|" * (4 * m)]
        for name, row in block["loops"].items():
            if "failed" in row:
                lines.append(f"| {name} | " + f"failed: {row['failed']} |" +
                             " |" * (4 * m - 1))
                continue
            cells = []
            for c, ratio in zip(row["channels"], row.get("error_ratio_to_coupled",
                                                         [None] * m)):
                tta = c["time_to_accuracy"]
                cells += [_g(c["max_error_second_half"]),
                          "" if ratio is None else f"{ratio:.3g}",
                          _g(c["max_error"]), "never" if tta is None else f"{tta:.3g} s"]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines += ["", _coupling_sentence(block["loops"])]
        lines += ["", "| loop | " + " | ".join(
            f"u_{j + 1}: TV | u_{j + 1}: saturated" for j in range(m)) + " |",
            "|---|" + "---|" * (2 * m)]
        for name, row in block["loops"].items():
            if "failed" in row:
                continue
            lines.append(f"| {name} | " + " | ".join(
                f"{c['total_variation_u']:.3g} | {100 * c['saturated_fraction']:.2f} %"
                for c in row["channels"]) + " |")
    s = data.get("speed")
    if s is not None:
        per = s["per_sample_s"]
        lines += ["", "## Speed", "",
                  f"Timed alternately, {s['rounds']} rounds of {s['runs_per_round']} runs "
                  f"(medians); {s['machine']['cpu']}, {s['machine']['cores']} cores, load average "
                  f"{_load(s['load_average'])} (other processes slow every timing). "
                  f"The arm: {s['arm_samples']} samples x {s['arm_substeps']} RK4 step; "
                  f"the paper motor (benchmarks/run.py): {s['motor_samples']} samples x "
                  f"{s['motor_substeps']}.", "",
                  "| run | per sample | ratio |", "|---|---|---|",
                  f"| arm, `smcde.simulate(problem)` | {per['arm_smcde'] * 1e6:.2f} us | "
                  f"{s['arm_vs_c']:.1f}x the arm in C (target <= 1.5x) |",
                  f"| arm, hand-written C, gcc -O2 (`arm_loop.c`) | {per['arm_c'] * 1e6:.3f} us "
                  f"| {s['arm_c_vs_motor_c_per_sample']:.1f}x the motor in C per sample |",
                  f"| paper motor, `smcde.simulate(problem)` | {per['motor_smcde'] * 1e6:.3f} us "
                  f"| {s['motor_vs_c']:.2f}x the motor in C |",
                  f"| paper motor, hand-written C (`reference_loop.c`) | "
                  f"{per['motor_c'] * 1e6:.3f} us | |",
                  "", f"The arm's run costs {s['arm_vs_motor_per_sample']:.0f}x the paper "
                  f"motor's per sample in smcde. smcde and the C arm agree to "
                  f"{s['arm_max_state_difference_vs_c']:.1e} in the state and "
                  f"{s['arm_max_u_difference_vs_c']:.1e} N m in u over the run (the same "
                  "arithmetic in another order: the C solves B_hat v = w as v = M_hat w). "
                  f"Per sample smcde's loop runs {s['arm_instructions_per_sample']} "
                  "instructions of the expression interpreter (the definitions, f_hat and "
                  "B_hat once, the definitions, f and B at each RK4 stage; "
                  f"{s['arm_unfused_instructions_per_sample']} before a load and the "
                  "operation using it were fused into one, `smcde.control.fused`): "
                  f"{s['arm_ns_per_instruction']:.1f} ns per instruction, the whole sample "
                  "included."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "results.md")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--no-speed", action="store_true")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    data = {"comparison": comparison()}
    if not args.no_speed:
        data["speed"] = speed(args.rounds, args.runs)
    text = render(data, time.perf_counter() - started)
    args.out.write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(data, indent=1, allow_nan=False,
                                                        default=str) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
