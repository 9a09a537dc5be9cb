"""smcde benchmark: one command, one table, ``benchmarks/results.json``.

    python benchmarks/run.py [--quick] [--row command] [--arm-only]

Everything is measured in this process (or in fresh subprocesses for the
first-call times) against references run in the same script: a hand-written C
loop compiled here with gcc -O2, a plain Python loop, python-control and OpenSMC
(each when installed). The scenario is the paper motor loop of the engine issue:
n = 2, t_final = 20 s, Ts = 1 ms, one RK4 step per sample, boundary-layer (sat)
switching. Beside it, the two-link arm of benchmarks/mimo (two inputs, B = M(q)^-1)
against the same arm written by hand in C (``benchmarks/mimo/arm_loop.c``): one run and
a batch of its payload variants per core. Targets are reported as ratios, never asserted.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from reproduce_times import reproduce_times

import smcde
from smcde.control.auxiliary import zoh_discretization

HERE = Path(__file__).resolve().parent
SCENARIO = {"controller.b_hat": 23.0, "controller.switching": "sat"}


def scenario():
    return smcde.load_scenario("paper-motor-feasible").with_values(SCENARIO)


def median_time(fn, repeats: int) -> float:
    return statistics.median(_times(fn, repeats))


def best_time(fn, repeats: int) -> float:
    """Fastest of several runs: the least disturbed by other load on a shared machine."""
    return min(_times(fn, repeats))


def _times(fn, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


# --- references -------------------------------------------------------------------------

def c_reference():
    """Compile reference_loop.c with gcc -O2; returns (a call of one run, the final x)."""
    build = Path(tempfile.mkdtemp(prefix="smcde-bench-"))
    lib = build / "libref.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib),
                    str(HERE / "reference_loop.c"), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    sc = scenario()
    count = sc.simulation.n_samples
    phi_m, gamma = zoh_discretization(sc.controller.m, 1e-3)
    phi_m, gamma = np.ascontiguousarray(phi_m), np.ascontiguousarray(gamma)
    out_x, out_lam = np.empty((count, 2)), np.empty((count, 2))
    out_sig = np.empty((7, count))
    ptr = ctypes.POINTER(ctypes.c_double)
    dll.run_loop.argtypes = [ctypes.c_long] + [ctypes.c_double] * 9 + [ptr] * 5
    args = (count, 1e-3, 23.0, 23.0, 0.5, 10.5, 10.0, 5.0, 5.0, 0.05,
            *(a.ctypes.data_as(ptr) for a in (phi_m, gamma, out_x, out_lam, out_sig)))
    dll.run_loop(*args)
    return (lambda: dll.run_loop(*args)), out_x[-1].copy()


def python_loop() -> float:
    """The same loop in plain Python floats (what smcde 0.1 ran before the kernel)."""
    phi_m, gamma = zoh_discretization([5.0, 5.0], 1e-3)
    (p00, p01), (p10, p11) = phi_m.tolist()
    g0, g1 = gamma.tolist()
    start = time.perf_counter()
    x1 = x2 = l1 = l2 = 0.0
    ts, half = 1e-3, 5e-4
    for k in range(20001):
        t = k * ts
        e0 = x1 - math.sin(t) - l1
        e1 = x2 - math.cos(t) - (-5.0 * l1 + l2)
        s = 10.0 * e0 + e1
        q = s / 0.05
        v = (-10.0 * e1 - math.sin(t) + 25.0 * l1 - 10.0 * l2
             - 10.5 * (1.0 if q > 1 else (-1.0 if q < -1 else q))) / 23.0
        u = 0.5 if v > 0.5 else (-0.5 if v < -0.5 else v)
        du = u - v
        if k == 20000:
            break
        bu = 23.0 * u
        d0, d1, d2 = (10 * math.sin(t), 10 * math.sin(t + half), 10 * math.sin(t + ts))
        k1b, k2b, k3b, k4b = bu + d0, bu + d1, bu + d1, bu + d2
        x1 += ts / 6 * (x2 + 2 * (x2 + half * k1b) + 2 * (x2 + half * k2b) + x2 + ts * k3b)
        x2 += ts / 6 * (k1b + 2 * k2b + 2 * k3b + k4b)
        drive = 23.0 * du
        l1, l2 = p00 * l1 + p01 * l2 + g0 * drive, p10 * l1 + p11 * l2 + g1 * drive
    return time.perf_counter() - start


def python_control() -> float | None:
    """python-control input_output_response of the same loop, continuous (RK45)."""
    try:
        import control
    except ImportError:
        return None

    def update(t, z, u_in, params):
        x1, x2, l1, l2 = z
        e0, e1 = x1 - np.sin(t) - l1, x2 - np.cos(t) - (-5 * l1 + l2)
        s = 10 * e0 + e1
        v = (-10 * e1 - np.sin(t) + 25 * l1 - 10 * l2 - 10.5 * np.clip(s / 0.05, -1, 1)) / 23
        u = np.clip(v, -0.5, 0.5)
        return [x2, 23 * u + 10 * np.sin(t), -5 * l1 + l2, -5 * l2 + 23 * (u - v)]

    system = control.nlsys(update, None, states=4, inputs=0, outputs=4, name="smc")
    t = np.linspace(0.0, 20.0, 20001)
    start = time.perf_counter()
    control.input_output_response(system, t, 0, [0, 0, 0, 0])
    return time.perf_counter() - start


def opensmc() -> float | None:
    """OpenSMC 2.0 Simulator with its ClassicalSMC (no saturation, no compensation)."""
    try:
        from opensmc.controllers import ClassicalSMC
        from opensmc.plants import DoubleIntegrator
        from opensmc.simulator import Simulator
    except ImportError:
        return None
    plant = DoubleIntegrator(J=1 / 23)
    ctrl = ClassicalSMC(c=10.0, k=0.0, eta=10.5, J=1 / 23)
    sim = Simulator(dt=1e-3, T=20.0, method="rk4")

    def ref(t):  # its Simulator takes (x_ref, x_ref') only, so y_d'' is not fed forward
        return np.array([np.sin(t), np.cos(t)])

    def dist(t):
        return np.array([0.0, 10 * np.sin(t) / 23])

    start = time.perf_counter()
    sim.run(ctrl, plant, ref, dist)
    return time.perf_counter() - start


# --- smcde ------------------------------------------------------------------------------

FIRST_CALL = """
import time
start = time.perf_counter()
import smcde
imported = time.perf_counter()
sc = smcde.load_scenario("paper-motor-feasible").with_values(
    {"controller.b_hat": 23.0, "controller.switching": "sat"})
smcde.simulate(sc)
print(imported - start, time.perf_counter() - start)
"""


def _first_call(env: dict) -> tuple[float, float]:
    done = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, capture_output=True,
                          text=True, check=True)
    imported, total = map(float, done.stdout.strip().splitlines()[-1].split())
    return imported, total


def installed_first_call() -> tuple[float, float, float]:
    """The first call as a fresh installation makes it: the package copied as the build
    copies it, the build's ahead-of-time step (``python -m smcde.warmup
    --stamp``) run on the copy, then a fresh process on the copy without
    ``NUMBA_CACHE_DIR``. Returns (import, first call, the build step's seconds)."""
    import shutil

    root = Path(tempfile.mkdtemp(prefix="smcde-installed-"))
    shutil.copytree(Path(smcde.__file__).parent, root / "smcde",
                    ignore=shutil.ignore_patterns("__pycache__", "_kernels.json"))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "smcde.warmup", "--stamp"], env=env,
                   cwd=str(root), check=True, capture_output=True)
    build = time.perf_counter() - start
    imported, total = _first_call(env)
    shutil.rmtree(root, ignore_errors=True)
    return imported, total, build


def first_call_times() -> dict[str, float]:
    """Fresh processes: import + first simulate, with an empty and a warm Numba cache,
    and as installed (the build's ahead-of-time loops, :func:`installed_first_call`).

    Also the import alone (``*_import``), which is part of every first call.
    """
    cache = tempfile.mkdtemp(prefix="smcde-numba-cache-")
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = {"numpy_start": median_time(lambda: subprocess.run(
        [sys.executable, "-c", "import numpy"], check=True), 3)}
    for label in ("compile", "cache_load"):
        out[f"{label}_import"], out[label] = _first_call(env)
    out["installed_import"], out["installed"], out["build_step"] = installed_first_call()
    return out


def batch_times(size: int, c_call=None) -> dict[str, float]:
    """Per-variant batch times on 1 and 2 cores; with ``c_call`` (the C loop) also the
    1-core batch against C timed alternately in 7 rounds (the median of the rounds'
    ratios: the load of this shared machine changes over seconds)."""
    sc = smcde.resolve(scenario())  # resolved once, as a study does
    b = np.linspace(18.0, 28.0, size)
    smcde.simulate_batch(sc, {"plant.b": b[:8]})  # warm-up (compile or cache load)
    out = {}
    if c_call is not None:
        ratios = []
        for _ in range(7):
            per_variant = best_time(lambda: smcde.simulate_batch(
                sc, {"plant.b": b}, workers=1, chunk_size=size), 1) / size
            ratios.append(per_variant / median_time(c_call, 20))
        out["per_variant_1_core_vs_c_alternating"] = statistics.median(ratios)
    for workers in (1, 2):
        seconds = best_time(lambda w=workers: smcde.simulate_batch(
            sc, {"plant.b": b}, workers=w, chunk_size=size), 5)
        out[f"per_variant_{workers}_core"] = seconds / size
    out["speedup_2_cores"] = out["per_variant_1_core"] / out["per_variant_2_core"]
    return out


PEAK_MEMORY = """
import resource, numpy as np, smcde
sc = smcde.load_scenario("paper-motor-feasible").with_values(
    {"controller.b_hat": 23.0, "controller.switching": "sat", "simulation.t_final": %s})
res = smcde.simulate_batch(sc, {"plant.b": np.linspace(18.0, 28.0, %d),
                                "controller.eta": np.linspace(10.5, 14.0, %d)})
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""


def peak_memory(size: int, t_final: float) -> float:
    code = PEAK_MEMORY % (t_final, size, size)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return float(done.stdout.strip().splitlines()[-1])


def tune_time() -> float:
    """``smcde.studies.tune.tune`` in this process (imported, compiled), wall seconds."""
    from smcde.studies.tune import tune
    sc = smcde.load_scenario("paper-motor-feasible")
    return median_time(lambda: tune(sc), 1)


def tune_command_time() -> dict[str, float]:
    """``smcde tune paper-motor-feasible`` as a user runs it (fresh process, cache warm)."""
    out = Path(tempfile.mkdtemp(prefix="smcde-bench-tune-")) / "out"
    before = os.times()
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import sys; from smcde.cli import main; "
                    "sys.exit(main(sys.argv[1:]))", "tune", "paper-motor-feasible",
                    "--out", str(out)], check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = os.times()
    cpu = (after.children_user - before.children_user) + \
        (after.children_system - before.children_system)
    return {"wall_s": wall, "cpu_s": cpu}


def load_average() -> float | None:
    """1-minute load average (other processes on a shared machine slow every timing)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def implicit_ratio(rounds: int = 7, runs: int = 10) -> dict[str, float]:
    """The implicit discretisation's kernel time per run over the explicit one's
    (controller.discretization, issue 32: target <= 1.2x), the same resolved scenario
    otherwise, and the implicit law with its one-sample disturbance estimate
    (controller.disturbance_estimate) over the explicit one's, timed alternately (median
    of the rounds' ratios: the load of this shared machine changes over seconds)."""
    explicit = smcde.resolve(scenario())
    implicit = smcde.resolve(scenario().with_values({"controller.discretization": "implicit"}))
    estimated = smcde.resolve(scenario().with_values({
        "controller.discretization": "implicit",
        "controller.disturbance_estimate": "one-sample"}))
    for problem in (explicit, implicit, estimated):
        smcde.simulate(problem)  # compiled and warm
    ratios, ratios_estimate, times = [], [], []
    for _ in range(rounds):
        te = median_time(lambda: smcde.simulate(explicit), runs)
        ti = median_time(lambda: smcde.simulate(implicit), runs)
        td = median_time(lambda: smcde.simulate(estimated), runs)
        ratios.append(ti / te)
        ratios_estimate.append(td / te)
        times.append((te, ti, td))
    return {"ratio": statistics.median(ratios),
            "ratio_estimate": statistics.median(ratios_estimate),
            "explicit_s": statistics.median(t[0] for t in times),
            "implicit_s": statistics.median(t[1] for t in times),
            "estimate_s": statistics.median(t[2] for t in times)}


def command_scenario():
    """The benchmark scenario with ``reference.source = "command"``: its y_d sent as the
    command, through a reference filter at 50 rad/s (issue 28: the filter in the loop)."""
    from smcde.scenario.serialise import scenario_dict
    data = scenario_dict(scenario())
    data["reference"] = {"source": "command", "command": data["reference"]["y_d"],
                         "filter_bandwidth": 50.0, "mu": data["reference"]["mu"]}
    return smcde.scenario_from_dict(data)


def command_ratio(rounds: int = 7, runs: int = 10) -> dict[str, float]:
    """The kernel's time per run with the reference filter in the controller sample
    (``reference.source = "command"``) over the same loop reading the y_d table
    (``source = "expression"``), timed alternately (median of the rounds' ratios); the
    filter's share is ratio - 1 (issue 28: at most 10 %). Each round takes the least CPU
    time of the thread over ``runs`` runs: a difference of some 20 ns per sample is lost
    in the wall time of a shared machine (measured: wall ratios 1.1-3.5 within minutes).
    ``ratio_low``, ``ratio_high`` are the rounds' extremes."""
    table = smcde.resolve(scenario())
    filtered = smcde.resolve(command_scenario())
    smcde.simulate(table)
    smcde.simulate(filtered)  # compiled and warm

    def cpu(fn) -> float:
        out = []
        for _ in range(runs):
            start = time.thread_time()
            fn()
            out.append(time.thread_time() - start)
        return min(out)
    ratios, times = [], []
    for _ in range(rounds):
        te = cpu(lambda: smcde.simulate(table))
        tc = cpu(lambda: smcde.simulate(filtered))
        ratios.append(tc / te)
        times.append((te, tc))
    return {"ratio": statistics.median(ratios), "ratio_low": min(ratios),
            "ratio_high": max(ratios), "rounds": rounds,
            "expression_s": statistics.median(t[0] for t in times),
            "command_s": statistics.median(t[1] for t in times)}


def command_row() -> dict:
    """Only the reference filter's row (:func:`command_ratio`), written into the
    ``command_vs_expression`` entry and its target of an existing ``results.json`` (the
    other rows as they were), with this run's machine and load beside it."""
    path = HERE / "results.json"
    results = json.loads(path.read_text())
    load_start = load_average()
    commanded = command_ratio()
    commanded["load_average"] = {"start": load_start, "end": load_average()}
    commanded["machine"] = machine()
    results["command_vs_expression"] = commanded
    results["targets"]["reference_filter_within_1_1x"] = commanded["ratio"]
    path.write_text(json.dumps(results, indent=2) + "\n")
    return results


def _mimo_benchmark():
    """benchmarks/mimo/run.py as a module: the arm scenario and its hand-written C loop."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("smcde_mimo_benchmark",
                                                  HERE / "mimo" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def arm_ratios(rounds: int = 7, runs: int = 5, size: int = 64) -> dict[str, float]:
    """The two-link arm (benchmarks/mimo/arm.toml with its payload, 10 s, Ts = 1 ms, one
    RK4 step per sample) against the same arm written by hand in C (arm_loop.c, gcc
    -O2): one run (``smcde.simulate`` of the resolved problem) and a batch of ``size``
    variants of the payload on one core (``smcde.simulate_batch``, ``workers=1``) per
    variant, each over the C loop's time, timed alternately in ``rounds`` (the median of
    the rounds' ratios). Each time is the least CPU time of the process over ``runs``
    runs (one batch per round; the batch's rows run on a worker thread): the arm takes
    some 10 ms and the load of this shared machine changes over seconds."""
    mimo = _mimo_benchmark()
    from smcde.model.channels import resolve_channels
    arm = resolve_channels(smcde.load_scenario(HERE / "mimo" / "arm.toml")
                           .with_values(mimo.PAYLOAD))
    masses = np.linspace(1.0, 1.6, size)
    result = smcde.simulate(arm)
    smcde.simulate_batch(arm, {"plant.params.m2": masses[:4]}, workers=1)  # warm-up
    run_c, c_x, _ = mimo.arm_c_reference(arm)

    def cpu(fn, repeats: int) -> float:
        out = []
        for _ in range(repeats):
            start = time.process_time()
            fn()
            out.append(time.process_time() - start)
        return min(out)
    single, batch, times = [], [], []
    for _ in range(rounds):
        tc = cpu(run_c, runs)
        ts = cpu(lambda: smcde.simulate(arm), runs)
        tb = cpu(lambda: smcde.simulate_batch(arm, {"plant.params.m2": masses}, workers=1,
                                              chunk_size=size), 1) / size
        single.append(ts / tc)
        batch.append(tb / tc)
        times.append((ts, tb, tc))
    return {"single_vs_c": statistics.median(single),
            "batch_per_variant_vs_c": statistics.median(batch),
            "single_s": statistics.median(t[0] for t in times),
            "batch_per_variant_s": statistics.median(t[1] for t in times),
            "c_s": statistics.median(t[2] for t in times),
            "samples": len(arm.t), "substeps": arm.substeps, "batch_size": size,
            "max_state_difference_vs_c": float(np.max(np.abs(result.x - c_x)))}


def machine() -> dict[str, str]:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": str(os.cpu_count()), "python": platform.python_version(),
            "platform": platform.platform(), "smcde": smcde.__version__}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches, no tune")
    parser.add_argument("--row", choices=("command",),
                        help="run this row only, updating it in results.json")
    parser.add_argument("--arm-only", action="store_true",
                        help="measure the two-link arm's rows only and put them into the "
                             "existing results.json (the other rows as they were)")
    args = parser.parse_args(argv)
    if args.row == "command":
        print(render(command_row()))
        return 0
    if args.arm_only:
        path = HERE / "results.json"
        results = json.loads(path.read_text())
        arm = arm_ratios()
        results["arm_vs_c"] = arm
        results["arm_vs_c"]["load_average"] = load_average()
        results["targets"]["arm_single_run_within_1_5x_c"] = arm["single_vs_c"]
        results["targets"]["arm_batch_per_variant_within_1_2x_c"] = \
            arm["batch_per_variant_vs_c"]
        path.write_text(json.dumps(results, indent=2) + "\n")
        print(render(results))
        return 0
    load_start = load_average()
    sc = smcde.resolve(scenario())  # parse and resolve once; time the run itself
    smcde.simulate(sc)  # warm-up
    run_c, c_final = c_reference()
    # smcde and C alternately, five rounds of ten runs each: the machine's load, which
    # changes over seconds, then slows both alike (the medians of the rounds are kept)
    parsed = scenario()  # a parsed scenario: simulate(scenario) resolves it (issue 21)
    smcde.simulate(parsed)

    def fresh():  # a new scenario object per call: resolve included every time
        return smcde.simulate(parsed.with_values({"controller.eta": parsed.controller.eta}))
    fresh()
    rounds = [(median_time(lambda: smcde.simulate(sc), 10), median_time(run_c, 10),
               median_time(lambda: smcde.simulate(parsed), 10), median_time(fresh, 10))
              for _ in range(5)]
    single = statistics.median(r[0] for r in rounds)
    c_time = statistics.median(r[1] for r in rounds)
    from_scenario = statistics.median(r[2] for r in rounds)
    from_new_scenario = statistics.median(r[3] for r in rounds)
    result = smcde.simulate(sc)
    agreement = float(np.max(np.abs(result.x[-1] - c_final)))
    rows = {"smcde_single_run": single, "c_reference": c_time,
            "smcde_simulate_scenario": from_scenario,
            "smcde_simulate_new_scenario": from_new_scenario,
            "python_loop": python_loop(), "python_control": python_control(),
            "opensmc": opensmc()}
    first = first_call_times()
    batch = batch_times(500 if args.quick else 4000, run_c)
    memory_size = 20000 if args.quick else 100000
    memory = peak_memory(memory_size, 2.0)
    tuned = None if args.quick else tune_time()
    command = None if args.quick else tune_command_time()
    reproduced = None if args.quick else reproduce_times()
    implicit = implicit_ratio()
    commanded = command_ratio()
    arm = arm_ratios()
    results = {
        "machine": machine(), "times_per_run_s": rows, "smcde_vs_c_final_state_diff": agreement,
        "first_call_s": first, "batch": batch, "peak_memory_mb": memory,
        "peak_memory_variants": memory_size, "tune_wall_time_s": tuned,
        "tune_command": command, "reproduce": reproduced,
        "load_average": {"start": load_start, "end": load_average()},
        "implicit_vs_explicit": implicit,
        "command_vs_expression": commanded,
        "arm_vs_c": arm,
        "targets": {
            "single_run_within_2x_c": single / c_time,
            "simulate_scenario_within_1_5x_c": from_scenario / c_time,
            "first_call_cache_load_under_3s": first["cache_load"],
            "first_call_installed_under_3s": first["installed"],
            "first_call_compile_under_3s": first["compile"],
            "batch_per_variant_within_1_1x_c": batch.get(
                "per_variant_1_core_vs_c_alternating", batch["per_variant_1_core"] / c_time),
            "two_cores_at_least_1_8x": batch["speedup_2_cores"],
            "implicit_within_1_2x_explicit": implicit["ratio"],
            "implicit_estimate_within_1_2x_explicit": implicit["ratio_estimate"],
            "reference_filter_within_1_1x": commanded["ratio"],
            "arm_single_run_within_1_5x_c": arm["single_vs_c"],
            "arm_batch_per_variant_within_1_2x_c": arm["batch_per_variant_vs_c"],
            "batch_100000_under_2gb_mb": memory,
            "tune_command_under_12s": None if command is None else command["wall_s"],
            "reproduce_under_20s": None if reproduced is None else
            reproduced["all_cores"]["wall_s"],
            "reproduce_all_cores_vs_one_process": None if reproduced is None else
            reproduced["all_cores"]["wall_s"] / reproduced["one_process"]["wall_s"],
        },
    }
    (HERE / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(render(results))
    return 0


def render(r: dict) -> str:
    t, c = r["times_per_run_s"], r["times_per_run_s"]["c_reference"]
    load = r.get("load_average") or {}
    lines = [f"machine: {r['machine']['cpu']}, {r['machine']['cores']} cores, Python "
             f"{r['machine']['python']}; load average {load.get('start')} at the start, "
             f"{load.get('end')} at the end", "",
             "| way to run the paper motor loop (20 s, Ts = 1 ms) | time per run | vs C |",
             "|---|---|---|"]
    names = {"c_reference": "hand-written C, gcc -O2",
             "smcde_single_run": "smcde.simulate(problem) (resolved once)",
             "smcde_simulate_scenario": "smcde.simulate(scenario) (the same scenario object)",
             "smcde_simulate_new_scenario": "smcde.simulate(sc.with_values(...)) (a new "
                                            "scenario per call: resolved every time)",
             "python_loop": "plain Python loop",
             "python_control": "python-control input_output_response (RK45)",
             "opensmc": "OpenSMC 2.0 Simulator + ClassicalSMC"}
    for key, label in names.items():
        value = t.get(key)
        lines.append(f"| {label} | " + ("not installed | |" if value is None else
                                         f"{value * 1e3:.2f} ms | {value / c:.2f}x |"))
    b = r["batch"]

    def verdict(value: float, limit: float, below: bool = True) -> str:
        met = value <= limit if below else value >= limit
        return "met" if met else f"missed by {abs(value - limit):.2g}"

    single = t["smcde_single_run"] / c
    per_variant = b["per_variant_1_core"] / c
    first = r["first_call_s"]
    lines += ["", "| measure | value | target | |", "|---|---|---|---|",
              f"| smcde single run / C | {single:.2f}x | <= 2x | {verdict(single, 2.0)} |",
              *([f"| simulate(scenario) / C (resolve kept on the scenario) | "
                 f"{t['smcde_simulate_scenario'] / c:.2f}x | <= 1.5x | "
                 f"{verdict(t['smcde_simulate_scenario'] / c, 1.5)} |"]
                if t.get("smcde_simulate_scenario") else []),
              *([f"| first call, empty cache / a bare `python -c \"import numpy\"` | "
                 f"{first['compile'] / first['numpy_start']:.1f}x "
                 f"({first['numpy_start']:.2f} s) | | |"] if first.get("numpy_start") else []),
              *([f"| first call after installation (fresh process; the build compiled the "
                 f"loops ahead of time, {first['build_step']:.0f} s) | "
                 f"{first['installed']:.2f} s (import {first['installed_import']:.2f} s) | "
                 f"< 3 s | {verdict(first['installed'], 3.0)} |"]
                if first.get("installed") else []),
              f"| first call, fresh process, Numba cache empty (no build-time loops: "
              f"another CPU or Numba, or NUMBA_CACHE_DIR) | {first['compile']:.2f} s "
              f"(import {first['compile_import']:.2f} s) | | |",
              f"| first call, fresh process, cache present | {first['cache_load']:.2f} s "
              f"(import {first['cache_load_import']:.2f} s) | < 3 s | "
              f"{verdict(first['cache_load'], 3.0)} |",
              f"| batch per variant, 1 core / C | {per_variant:.2f}x "
              f"({b['per_variant_1_core'] * 1e3:.2f} ms) | <= 1.1x | "
              f"{verdict(per_variant, 1.1)} |",
              *([f"| batch per variant, 1 core / C, timed alternately (median of 7 rounds) | "
                 f"{b['per_variant_1_core_vs_c_alternating']:.2f}x | <= 1.1x | "
                 f"{verdict(b['per_variant_1_core_vs_c_alternating'], 1.1)} |"]
                if b.get("per_variant_1_core_vs_c_alternating") else []),
              f"| batch, 2 cores vs 1 | {b['speedup_2_cores']:.2f}x faster | >= 1.8x | "
              f"{verdict(b['speedup_2_cores'], 1.8, below=False)} |",
              f"| peak memory, batch of {r['peak_memory_variants']} variants (t_final 2 s) | "
              f"{r['peak_memory_mb']:.0f} MB | < 2048 MB | {verdict(r['peak_memory_mb'], 2048)} |"]
    implicit = r.get("implicit_vs_explicit")
    if implicit is not None:
        lines.append(f"| implicit law / explicit law, one run each (controller.discretization, "
                     f"timed alternately) | {implicit['ratio']:.2f}x "
                     f"({implicit['implicit_s'] * 1e3:.2f} ms vs "
                     f"{implicit['explicit_s'] * 1e3:.2f} ms) | <= 1.2x | "
                     f"{verdict(implicit['ratio'], 1.2)} |")
        if "ratio_estimate" in implicit:
            lines.append(f"| implicit law + one-sample disturbance estimate / explicit law "
                         f"(controller.disturbance_estimate, timed alternately) | "
                         f"{implicit['ratio_estimate']:.2f}x "
                         f"({implicit['estimate_s'] * 1e3:.2f} ms vs "
                         f"{implicit['explicit_s'] * 1e3:.2f} ms) | <= 1.2x | "
                         f"{verdict(implicit['ratio_estimate'], 1.2)} |")
    commanded = r.get("command_vs_expression")
    if commanded is not None:
        spread = (f", rounds {commanded['ratio_low']:.3f}-{commanded['ratio_high']:.3f}x"
                  if "ratio_low" in commanded else "")
        lines.append(f"| run with the reference filter (reference.source = \"command\") / "
                     f"with the y_d table, one run each (timed alternately) | "
                     f"{commanded['ratio']:.3f}x ({commanded['command_s'] * 1e3:.2f} ms vs "
                     f"{commanded['expression_s'] * 1e3:.2f} ms{spread}) | <= 1.1x | "
                     f"{verdict(commanded['ratio'], 1.1)} |")
    arm = r.get("arm_vs_c")
    if arm is not None:
        lines.append(f"| two-link arm (benchmarks/mimo, {arm['samples']} samples x "
                     f"{arm['substeps']} RK4 step), smcde.simulate(problem) / the arm in C "
                     f"(arm_loop.c, gcc -O2), CPU time, timed alternately | "
                     f"{arm['single_vs_c']:.1f}x ({arm['single_s'] * 1e3:.2f} ms vs "
                     f"{arm['c_s'] * 1e3:.2f} ms) | <= 1.5x | "
                     f"{verdict(arm['single_vs_c'], 1.5)} |")
        lines.append(f"| two-link arm, batch of {arm['batch_size']} payload variants on 1 "
                     f"core, per variant / the arm in C | "
                     f"{arm['batch_per_variant_vs_c']:.1f}x "
                     f"({arm['batch_per_variant_s'] * 1e3:.2f} ms) | <= 1.2x | "
                     f"{verdict(arm['batch_per_variant_vs_c'], 1.2)} |")
    command = r.get("tune_command")
    if command is not None:
        lines.append(f"| smcde tune paper-motor-feasible (NP = 50, G = 200, 10 050 gain vectors; "
                     f"fresh process, with its outputs) | {command['wall_s']:.1f} s "
                     f"({command['cpu_s']:.1f} s CPU) | < 12 s | "
                     f"{verdict(command['wall_s'], 12.0)} |")
    if r["tune_wall_time_s"] is not None:
        lines.append(f"| tune() of the same, in this process | {r['tune_wall_time_s']:.1f} s "
                     "| | |")
    rep = r.get("reproduce")
    if rep is not None:
        one, every = rep["one_process"], rep["all_cores"]

        def cpu(row: dict) -> str:
            return "" if row["cpu_s"] is None else f", {row['cpu_s']:.1f} s CPU"
        lines += [f"| smcde reproduce, every core ({r['machine']['cores']}; fresh process, "
                  f"with its outputs) | {every['wall_s']:.1f} s{cpu(every)} | < 20 s | "
                  f"{verdict(every['wall_s'], 20.0)} |",
                  f"| smcde reproduce in one process (baseline, same script) | "
                  f"{one['wall_s']:.1f} s{cpu(one)} | | |",
                  f"| reproduce, every core / one process | "
                  f"{every['wall_s'] / one['wall_s']:.2f}x | | |"]
    lines.append(f"| max difference of final state smcde vs C | "
                 f"{r['smcde_vs_c_final_state_diff']:.1e} | | |")
    if arm is not None:
        lines.append(f"| two-link arm: max difference of the state smcde vs C over the run "
                     f"| {arm['max_state_difference_vs_c']:.1e} | | |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
