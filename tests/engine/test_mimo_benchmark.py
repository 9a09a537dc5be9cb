"""benchmarks/mimo/run.py: its three loops are the ones it names, and what
docs/many-inputs.md says of them holds (the coupling's effect, Eq. 11's)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

import smcde
from smcde.engine.channels_simulate import channels_metrics

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo"


def _script():
    spec = importlib.util.spec_from_file_location("mimo_benchmark", BENCH / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _second_half(scenario):
    result = smcde.simulate(scenario)
    metrics = channels_metrics(result).channels
    return result, np.array([c.max_abs_tracking_error_second_half for c in metrics]), \
        [c.time_to_accuracy for c in metrics]


def test_the_three_loops_and_what_the_docs_say_of_them():
    script = _script()
    for name, (path, changes) in script.SCENARIOS.items():
        sc = smcde.load_scenario(path)
        sc = sc.with_values(changes) if changes else sc
        loops = script.variants(sc)
        assert list(loops) == list(script.LOOPS)
        m = sc.outputs
        decoupled = loops["decoupled"]
        for i in range(m):  # the diagonal of plant.b, the rest 0
            for j in range(m):
                assert decoupled.b_hat[i][j] == (sc.b[i][j] if i == j else "0")
        assert loops["no compensation"].compensation == "none"
        coupled, base, _ = _second_half(loops["coupled"])
        _, off, settled = _second_half(decoupled)
        plain, none, _ = _second_half(loops["no compensation"])
        ratio = off / base
        if name.startswith("two-link arm"):
            # "the arm never comes within mu (its errors are tens to hundreds of times larger)"
            assert all(t is None for t in settled)
            assert np.all((ratio > 10) & (ratio < 1000)), ratio
        else:
            # "the quadrotor's second-half errors are hundreds of times larger"
            assert np.all((ratio >= 100) & (ratio < 1000)), ratio
        # Eq. 11 changes the transient, not the second half
        np.testing.assert_allclose(none, base, rtol=1e-4)
        assert np.all(plain.lambda_ == 0.0) and np.any(coupled.lambda_ != 0.0)
        assert np.any(plain.x[: len(plain.t) // 10] != coupled.x[: len(plain.t) // 10])
