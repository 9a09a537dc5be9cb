"""The compensation study (smcde.studies.compensation) and ``smcde compensation``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import smcde
from smcde.cli.main import main
from smcde.reports.compensation_report import study_table
from smcde.studies.compensation import (
    CRITERION,
    SCALAR_METRICS,
    CompensationVariant,
    compare_compensation,
    rank,
)
from smcde.studies.sampling import parse_vary

from ..conftest import short

DATA = {
    "name": "cmp-test",
    "plant": {"order": 2, "f": "-0.4*x2", "b": 3.0, "u_max": 0.9, "u_min": -0.7,
              "disturbance": "0.4*sin(1.5*t)", "x0": [0.6, 0.0]},
    "reference": {"y_d": "sin(t)", "mu": 0.02},
    "controller": {"c": [5.0, 1.0], "eta": 0.6, "m": [3.0, 3.0], "switching": "tanh",
                   "boundary_layer": 0.05, "b_hat": 2.7},
    "simulation": {"t_final": 3.0, "sample_time": 0.005, "substeps": 1},
}


@pytest.fixture(scope="module")
def scenario():
    return smcde.scenario_from_dict(DATA)


@pytest.fixture(scope="module")
def study(scenario):
    return compare_compensation(scenario, laws=["smc", "super-twisting"])


def independent_metrics(compensation: str) -> dict[str, float]:
    """The sampled loop with DOP853 between samples and Eq. 11 by expm, written here."""
    ts, c, m = 0.005, np.array([5.0, 1.0]), np.array([3.0, 3.0])
    b, b_hat, eta, phi_bl, lo, hi = 3.0, 2.7, 0.6, 0.05, -0.7, 0.9
    a = np.array([[-m[0], 1.0], [0.0, -m[1]]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[1, 2] = a, 1.0
    step = expm(aug * ts)
    phi, gamma = step[:2, :2], step[:2, 2] * (compensation == "paper")
    x, lam = np.array([0.6, 0.0]), np.zeros(2)
    times = np.arange(601) * ts
    errors = []
    for k, t in enumerate(times):
        yd = np.array([math.sin(t), math.cos(t), -math.sin(t)])
        lam1 = [lam[0], a[0] @ lam]
        e = [x[0] - yd[0] - lam1[0], x[1] - yd[1] - lam1[1]]
        s = c[0] * e[0] + e[1]
        m_eq = -c[0] * e[1] + yd[2] + (a @ a)[0] @ lam - (-0.4 * x[1])
        v = (m_eq - eta * math.tanh(s / phi_bl)) / b_hat
        u = min(max(v, lo), hi)
        errors.append(x[0] - yd[0])
        if k == len(times) - 1:
            break
        sol = solve_ivp(lambda tt, z, u=u: [z[1], -0.4 * z[1] + b * u + 0.4 * math.sin(1.5 * tt)],
                        (t, t + ts), x, method="DOP853", rtol=1e-11, atol=1e-12)
        x = sol.y[:, -1]
        lam = phi @ lam + gamma * b_hat * (u - v)
    err = np.abs(errors)
    half = times >= times[-1] / 2
    return {"rms_tracking_error": float(np.sqrt(np.mean(err**2))),
            "max_abs_tracking_error": float(err.max()),
            "max_abs_tracking_error_second_half": float(err[half].max()),
            "rms_tracking_error_second_half": float(np.sqrt(np.mean(err[half] ** 2)))}


@pytest.mark.parametrize("compensation", ["none", "paper"])
def test_metrics_of_none_and_paper_agree_with_an_independent_simulation(study, compensation):
    variant = next(v for v in study.variants
                   if (v.law, v.compensation) == ("smc", compensation))
    assert not variant.diverged
    for name, value in independent_metrics(compensation).items():
        assert variant.metrics[name] == pytest.approx(value, rel=1e-5), name


def test_every_law_and_compensation_runs_once_with_the_metrics_json_keys(study):
    pairs = [(v.law, v.compensation) for v in study.variants]
    assert pairs == [("smc", c) for c in ("none", "paper", "deadzone", "chen-ge-ren")] + \
        [("super-twisting", c) for c in ("none", "paper", "deadzone", "chen-ge-ren",
                                         "back-calculation", "clamping")]
    for v in study.variants:
        assert tuple(v.metrics) == SCALAR_METRICS
    # the same run as smcde.simulate + compute_metrics gives
    for v in study.variants[:2]:
        metrics = smcde.compute_metrics(v.result)
        assert v.metrics[CRITERION] == metrics.max_abs_tracking_error_second_half
        assert v.metrics["saturated_fraction"] == metrics.saturated_fraction


def test_best_is_the_smallest_criterion(study):
    finite = [v for v in study.variants if not v.diverged]
    winner = min(finite, key=lambda v: v.metrics[CRITERION])
    assert study.best == {"law": winner.law, "compensation": winner.compensation}
    ranked = study.ranked()
    values = [v.criterion for v in ranked]
    assert values == sorted(values)


def _variant(comp, value, diverged=False):
    return CompensationVariant(law="smc", compensation=comp, metrics={CRITERION: value},
                               diverged=diverged)


def test_diverged_and_undefined_variants_rank_last_in_run_order():
    variants = [_variant("a", 0.5, diverged=True), _variant("b", 0.9), _variant("c", None),
                _variant("d", 0.1), _variant("e", float("nan")), _variant("f", 0.01, True)]
    assert [v.compensation for v in rank(variants)] == ["d", "b", "a", "c", "e", "f"]


def test_ties_are_ranked_by_the_documented_second_keys():
    """Equal criteria (issue 22: ordered arbitrarily before): the whole-run RMS error,
    then the input's total variation, then the run order."""
    from smcde.studies.compensation import TIE_BREAKERS

    assert TIE_BREAKERS == ("rms_tracking_error", "control_total_variation")

    def tied(comp, rms, tv):
        return CompensationVariant(law="smc", compensation=comp, diverged=False, metrics={
            CRITERION: 0.2, "rms_tracking_error": rms, "control_total_variation": tv})
    variants = [tied("a", 0.3, 5.0), tied("b", 0.1, 9.0), tied("c", 0.1, 2.0),
                tied("d", None, 1.0), tied("e", 0.1, 2.0), _variant("f", 0.05)]
    assert [v.compensation for v in rank(variants)] == ["f", "c", "e", "b", "a", "d"]


def test_json_schema(study):
    data = json.loads(json.dumps(study.to_dict()))
    assert data["criterion"] == "max_abs_tracking_error_second_half"
    assert set(data["best"]) == {"law", "compensation"}
    for entry in data["variants"]:
        assert set(entry) == {"law", "compensation", "metrics", "diverged"}


def test_sampled_plants_are_the_same_for_every_variant(scenario):
    dists = [parse_vary("b=uniform(2.0,4.0)"), parse_vary("x0=uniform(-1,1)")]
    st = compare_compensation(scenario, distributions=dists, samples=12, rng=3)
    columns = smcde.studies.sampling.sample_variants(dists, 12, 2, np.random.default_rng(3))
    for v in (st.variants[0], st.variants[1]):
        problem = smcde.resolve(scenario.with_values({"controller.compensation":
                                                      v.compensation}))
        direct = smcde.simulate_batch(problem, columns)
        assert v.sampled["success_rate"] == float(np.mean(direct.metrics["success"]))
        values = direct.metrics[CRITERION][~direct.metrics["diverged"]]
        assert v.sampled["q50"] == pytest.approx(float(np.quantile(values, 0.5)))
        # the quantiles say how many variants they cover (issue 19 point 5, here too)
        assert (v.sampled["quantile_variants"], v.sampled["variants"]) == \
            (int(np.sum(np.isfinite(values))), 12)
    table = "\n".join(study_table(st))
    assert "quantiles over" in table and f"{st.variants[0].sampled['quantile_variants']} of 12" \
        in table


def test_refuses_unknown_law_and_samples_without_distributions(scenario):
    with pytest.raises(smcde.ScenarioError, match="laws: 'pid' is not a law"):
        compare_compensation(scenario, laws=["pid"])
    with pytest.raises(smcde.ScenarioError, match="samples = 5"):
        compare_compensation(scenario, samples=5)


def test_cli_writes_json_and_figures_and_prints_the_table(tmp_path, capsys):
    path = tmp_path / "s.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(DATA))
    out = tmp_path / "out"
    status = main(["compensation", str(path), "--out", str(out), "--samples", "5",
                   "--vary", "b=uniform(2.5,3.5)"])
    assert status == 0
    text = capsys.readouterr().out
    assert "| rank | law | compensation |" in text and "best: smc / " in text
    data = json.loads((out / "compensation.json").read_text())
    assert len(data["variants"]) == 4 and data["samples"] == 5
    assert (out / "compensation.png").is_file() and (out / "compensation_sampled.png").is_file()


@pytest.mark.parametrize(("argv", "match"), [
    (["--laws", "smc,pid"], "--laws = 'smc,pid'"),
    (["--samples", "4"], "--samples and --vary go together"),
    (["--discretizations", "explicit,backward"], "--discretizations = 'explicit,backward'"),
], ids=["bad-law", "samples-alone", "bad-discretization"])
def test_cli_refuses_bad_options(tmp_path, capsys, argv, match):
    status = main(["compensation", "paper-motor-feasible", "--out", str(tmp_path / "o"), *argv])
    assert status == 2
    assert match in capsys.readouterr().err


def test_noisy_variants_are_compared_on_the_same_noise_and_rerun_to_their_numbers():
    """Common random numbers (issue 28, point 4): with a noisy sensor every law x
    compensation runs the nominal plant on stream sensor.stream and sampled plant i on
    stream sensor.stream + i, so their differences are the compensation's, not the
    noise's; each number is what the variant's own scenario gives, run here one at a
    time."""
    from smcde.studies.sampling import sample_variants

    sc = short("liu-motor", 0.5, sensor__measured="y", sensor__noise_std=2e-3,
               sensor__stream=3)
    dists = [smcde.parse_vary("b=uniform(120,150)")]
    study = smcde.compare_compensation(sc, distributions=dists, samples=2, rng=2)
    plants = sample_variants(dists, 2, 2, np.random.default_rng(2))["plant.b"]
    for v in study.variants:
        own = sc.with_values({"controller.law": v.law, "controller.compensation":
                              v.compensation})
        nominal = smcde.compute_metrics(smcde.simulate(own)).to_dict()
        assert v.metrics["rms_tracking_error"] == pytest.approx(
            nominal["rms_tracking_error"], rel=1e-9, abs=0), v.label
        errors = [smcde.compute_metrics(smcde.simulate(own.with_values(
            {"plant.b": float(b), "sensor.stream": 3 + i}))).to_dict()[
                "max_abs_tracking_error_second_half"] for i, b in enumerate(plants)]
        assert v.sampled["q50"] == pytest.approx(float(np.median(errors)), rel=1e-9,
                                                 abs=0), v.label


def test_the_discretization_is_one_more_column():
    """discretizations = explicit and implicit: every law x compensation with each, the
    implicit variants' metrics those of the scenario run with the implicit law."""
    sc = smcde.scenario_from_dict({**DATA, "controller": {**DATA["controller"],
                                                          "switching": "sat"}})
    st = compare_compensation(sc, discretizations=["explicit", "implicit"])
    assert [(v.discretization, v.compensation) for v in st.variants] == \
        [(d, c) for d in ("explicit", "implicit") for c in ("none", "paper", "deadzone",
                                                            "chen-ge-ren")]
    for v in st.variants[4:]:
        run = smcde.simulate(sc.with_values({"controller.compensation": v.compensation,
                                             "controller.discretization": "implicit"}))
        m = smcde.compute_metrics(run)
        assert v.metrics[CRITERION] == pytest.approx(m.max_abs_tracking_error_second_half,
                                                     rel=1e-12)
        assert v.label.endswith(" / implicit")
    data = json.loads(json.dumps(st.to_dict()))
    assert {e["discretization"] for e in data["variants"]} == {"explicit", "implicit"}
    assert set(data["best"]) == {"law", "compensation", "discretization"}
    assert "| rank | law | compensation | discretization |" in "\n".join(study_table(st))
    assert list(st.to_dataframe().columns[:4]) == ["law", "compensation", "discretization",
                                                   "diverged"]
    with pytest.raises(smcde.ScenarioError, match="discretizations: 'backward'"):
        compare_compensation(sc, discretizations=["backward"])


def test_an_implicit_scenario_with_the_disturbance_estimate_keeps_it_in_its_column():
    """The estimate belongs to the implicit law: the implicit column runs it, the
    explicit column (which has no prediction to correct) runs without it."""
    sc = smcde.scenario_from_dict({**DATA, "controller": {
        **DATA["controller"], "switching": "sat", "discretization": "implicit",
        "disturbance_estimate": "one-sample"}})
    st = compare_compensation(sc, discretizations=["explicit", "implicit"])
    for v in st.variants:
        values = {"controller.compensation": v.compensation}
        if v.discretization == "explicit":
            values.update({"controller.discretization": "explicit",
                           "controller.disturbance_estimate": "none"})
        m = smcde.compute_metrics(smcde.simulate(sc.with_values(values)))
        assert v.metrics[CRITERION] == pytest.approx(m.max_abs_tracking_error_second_half,
                                                     rel=1e-12), v.label
