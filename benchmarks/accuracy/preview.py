"""What the implicit law should give on the paper's motor, before smcde has it.

    python benchmarks/accuracy/preview.py [--out benchmarks/accuracy/preview.md]

An independent loop, written here: the motor x1'' = b u + 10 sin t (b = 23) stepped
exactly over each sample with u held (the disturbance's integrals in closed form), the
auxiliary system of Eq. 11 by the matrix exponential of its augmented matrix, and the
controller of tests/reference_implicit.py (docs/implicit-law.md), explicit and
implicit. The numbers of ``paper-motor`` and ``paper-motor-feasible`` (y_d = sin t,
c = [10, 1], eta = 10.5, m = [5, 5], b_hat = 23, compensation ``paper``, x0 = 0) are
written below as the built-in files give them; nothing is taken from smcde. The explicit
rows are to be compared with smcde's (results.md, baseline): they check this loop.

"one-sample disturbance estimate" is the extension of docs/implicit-law.md, section 6:
the miss s_k - (the last sample's model-only prediction of s_k) added to the
prediction. Then b_hat is made wrong (b / b_hat from 0.5 to 2.5) on the feasible motor,
and last the law is given a noisy state.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.linalg import expm

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
from tests.reference_implicit import ImplicitLaw  # noqa: E402

B, D_AMP = 23.0, 10.0
MOTORS = {"paper-motor": 0.43, "paper-motor-feasible": 0.5}
RATIOS = (0.5, 0.8, 1.25, 1.5, 1.9, 2.5)
NOISES = (1e-5, 1e-4, 1e-3)


def run(law: ImplicitLaw, t_final: float, implicit: bool, compensation: str,
        miss: bool = False, noise: float = 0.0, seed: int = 1) -> dict:
    ts = law.ts
    m = np.asarray(law.m)
    a = np.diag(-m) + np.diag(np.ones(1), 1)
    big = np.zeros((3, 3))
    big[:2, :2], big[1, 2] = a, 1.0
    zoh = expm(big * ts)
    phi, gamma = zoh[:2, :2], zoh[:2, 2]
    if compensation == "none":
        gamma = np.zeros(2)
    samples = int(round(t_final / ts)) + 1
    x, lam = np.zeros(2), np.zeros(2)
    u_log, e_log, sat = np.empty(samples), np.empty(samples), 0
    previous = None  # the last sample's model-only prediction of s
    rng = np.random.default_rng(seed)
    for i in range(samples):
        t = i * ts
        yd = np.array([math.sin(t), math.cos(t), -math.sin(t)])
        measured = x + noise * rng.standard_normal(2) if noise else x
        if not implicit:
            out = law.explicit(measured, yd, lam)
        else:
            s_k = law.sample(measured, yd, lam).s
            out = law.sample(measured, yd, lam, miss=s_k - previous if miss and previous
                             is not None else 0.0)
            previous = out.prediction
        u_log[i], e_log[i] = out.u, x[0] - yd[0]
        sat += out.delta_u != 0.0
        lam = phi @ lam + gamma * (law.b_hat * out.delta_u)
        h, t1 = ts, t + ts
        x = np.array([x[0] + h * x[1] + 0.5 * B * out.u * h * h
                      + D_AMP * (h * math.cos(t) - (math.sin(t1) - math.sin(t))),
                      x[1] + B * out.u * h + D_AMP * (math.cos(t) - math.cos(t1))])
    half = np.arange(samples) * ts >= t_final / 2
    return {"tv": float(np.sum(np.abs(np.diff(u_log)))),
            "max_e": float(np.max(np.abs(e_log[half]))), "saturated": sat / samples}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "preview.md")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    lines = []
    for name, u_max in MOTORS.items():
        for ts in (1e-3, 5e-3):
            for label, switching, implicit, miss in (
                    ("sign, explicit", "sign", False, False),
                    ("sign, implicit", "sign", True, False),
                    ("sign, implicit + one-sample disturbance estimate", "sign", True, True),
                    ("sat phi = 0.05, explicit", "sat", False, False)):
                law = ImplicitLaw(c=(10.0, 1.0), eta=10.5, k=0.0, m=(5.0, 5.0), b_hat=B,
                                  u_min=-u_max, u_max=u_max, ts=ts, switching=switching,
                                  phi=0.05)
                r = run(law, 10.0, implicit, "paper", miss)
                lines.append(f"| {name} | {ts:g} | {label} | {r['tv']:.4g} | "
                             f"{r['max_e']:.3g} | {100 * r['saturated']:.1f} % |")
    robust = []
    for ratio in RATIOS:
        cells = []
        for implicit, miss in ((False, False), (True, False), (True, True)):
            law = ImplicitLaw(c=(10.0, 1.0), eta=10.5, k=0.0, m=(5.0, 5.0), b_hat=B / ratio,
                              u_min=-0.5, u_max=0.5, ts=1e-3)
            r = run(law, 10.0, implicit, "paper", miss)
            cells.append(f"{r['tv']:.4g} / {r['max_e']:.3g}")
        robust.append(f"| {ratio:g} | {B / ratio:.4g} | " + " | ".join(cells) + " |")
    noisy = []
    for eps in NOISES:
        cells = []
        for switching, implicit, miss in (("sign", False, False), ("sign", True, False),
                                          ("sign", True, True), ("sat", False, False)):
            law = ImplicitLaw(c=(10.0, 1.0), eta=10.5, k=0.0, m=(5.0, 5.0), b_hat=B,
                              u_min=-0.5, u_max=0.5, ts=1e-3, switching=switching, phi=0.05)
            r = run(law, 10.0, implicit, "paper", miss, noise=eps)
            cells.append(f"{r['tv']:.4g} / {r['max_e']:.3g}")
        noisy.append(f"| {eps:g} | " + " | ".join(cells) + " |")
    seconds = time.perf_counter() - start
    text = "\n".join([
        "# Preview: the implicit sign law on the paper's motor (reference implementation)",
        "", f"Generated by `python benchmarks/accuracy/preview.py` in {seconds:.0f} s: an "
        "independent loop with tests/reference_implicit.py, not smcde (see the script's "
        "docstring). t_final = 10 s, compensation paper, b_hat = b = 23; TV(u) over the "
        "run, max |y - y_d| over t >= 5 s, samples with v outside the limits.", "",
        "| scenario | Ts [s] | law | TV(u) | max \\|y - y_d\\|, 2nd half | saturated |",
        "|---|---|---|---|---|---|", *lines, "",
        "## A wrong b_hat", "",
        "paper-motor-feasible at Ts = 1 ms, b = 23, b_hat = b / ratio; each cell TV(u) / "
        "max |y - y_d| over the second half.", "",
        "| b / b_hat | b_hat | sign, explicit | sign, implicit | sign, implicit + one-sample "
        "disturbance estimate |", "|---|---|---|---|---|", *robust, "",
        "## Measurement noise", "",
        "paper-motor-feasible at Ts = 1 ms, Gaussian noise of standard deviation eps on "
        "both measured states (seed 1), the law on the noisy state; each cell TV(u) / "
        "max |y - y_d| over the second half (of the true state).", "",
        "| eps | sign, explicit | sign, implicit | sign, implicit + disturbance estimate | "
        "sat phi = 0.05, explicit |", "|---|---|---|---|---|", *noisy, ""])
    args.out.write_text(text)
    print(f"wrote {args.out} in {seconds:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
