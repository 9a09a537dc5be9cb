"""Fit quality and uncertainty of estimates; garbage logs fail or warn (t in ms, y in degrees).

The logs are closed-loop runs of liu-motor (x2' = -25 x2 + 133 u, the disturbance
switched off so that the model is exact), written by ``SimulationResult.to_csv`` and
then spoilt: t x 1000 (milliseconds), y x 180/pi (degrees), or Gaussian noise on y.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import smcde
from smcde.cli.main import main
from smcde.errors import EstimationError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.datafile import read_log
from smcde.estimation.fit_quality import R2_WARNING, fit_quality, milliseconds_evidence
from smcde.estimation.identification import run_experiment
from smcde.estimation.optimizers import DESettings, minimize
from smcde.model.plant import Plant

TRUE = {"b": 133.0, "a": 25.0}


def _liu(**values):
    """liu-motor without d(t), cut to 1 s, estimating b and a; ``__`` for the dot."""
    changes = {"simulation.t_final": 1.0, "plant.disturbance": "0",
               "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
               "estimation.population": 30, "estimation.generations": 100}
    changes.update({k.replace("__", "."): v for k, v in values.items()})
    return smcde.load_scenario("liu-motor").with_values(changes)


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    """(header, table) of trajectory.csv of the 1 s closed-loop run (1001 samples)."""
    path = tmp_path_factory.mktemp("log") / "trajectory.csv"
    smcde.simulate(_liu()).to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def _log(trajectory, path, *, time=1.0, angle=1.0, noise=0.0, seed=0):
    """Write the log with t x ``time``, x_1, x_2, y x ``angle`` and noise on y."""
    header, table = trajectory
    table = table.copy()
    table[:, 0] *= time
    for name in ("x_1", "x_2", "y"):
        table[:, header.index(name)] *= angle
    y = header.index("y")
    table[:, y] += noise * np.random.default_rng(seed).standard_normal(len(table))
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.12g")
    return path


def _cli(tmp_path, scenario, log, *extra):
    toml = tmp_path / "scenario.toml"
    toml.write_text(scenario.to_toml())
    return main(["estimate", str(toml), "--data", str(log), "--out", str(tmp_path / "out"),
                 *extra])


def test_a_log_with_t_in_milliseconds_exits_1(trajectory, tmp_path, capsys):
    # Measured: r2 = -1685 on the first 201 samples (the diagnosis needs no more: its
    # cost grows with the log); the model's fastest time constant is 1/25 s, and the
    # log's step of 1 "s" is 25 of them.
    header, table = trajectory
    log = _log((header, table[:201]), tmp_path / "ms.csv", time=1000.0)
    sc = _liu(estimation__population=10, estimation__generations=5)
    assert _cli(tmp_path, sc, log) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: DE on logged output ms.csv")
    assert "t is most likely in milliseconds (divide it by 1000" in err
    assert "25 times the plant's fastest time constant 1/rho = 0.04 s" in err
    assert not (tmp_path / "out" / "estimation.json").exists()


def test_a_diverging_model_fails_after_exactly_np_g_plus_1_candidates(trajectory, tmp_path):
    # One RK4 step per 1 "s" sample with a = 25 (h rho = 25 > 2.785) diverges for every
    # b: J = inf everywhere. SciPy used to evaluate such a population again before
    # every generation (NP 2G = 20000 candidates for NP = 50, G = 200, not 10050).
    log = _log(trajectory, tmp_path / "ms.csv", time=1000.0)
    sc = _liu(simulation__substeps=1, estimation__parameters={"b": [1.0, 500.0]})
    crit = build_criterion(sc, read_log(log, order=2))
    for method in ("de", "pso"):
        run = minimize(crit, DESettings(F=0.7, CR=0.6, population=10, generations=6), method,
                       np.random.default_rng(1))
        assert run.fun == np.inf and run.nfev == 10 * 7 and np.all(np.isinf(run.history))
    with pytest.raises(EstimationError, match=r"J \(Eq. 10\) is not finite for any of the 70 "
                       r"candidates.*likely causes: t steps by 1 s \(median\), 25 times"):
        smcde.estimate(sc.with_values({"estimation.population": 10,
                                       "estimation.generations": 6}), data=log)


def test_a_log_with_y_in_degrees_warns_with_r2(trajectory, tmp_path, capsys):
    # Measured: b and a end at their bounds (500, 1) with r2 = 0.27: an estimate at
    # its bounds, with residuals that are far from white, is not determined (exit 4).
    log = _log(trajectory, tmp_path / "deg.csv", angle=180.0 / np.pi)
    sc = _liu()
    result = smcde.estimate(sc, data=log)
    assert result.fit["r2"] < R2_WARNING
    warnings = result.warnings
    assert any(w.startswith(f"WARNING: r2 = {result.fit['r2']:.4g} < 0.9") and
               "if it is an angle in degrees, convert it to radians" in w for w in warnings)
    assert any("at a bound of estimation.parameters" in w for w in warnings)
    assert any(w.startswith("WARNING: the residuals are not white") for w in warnings)
    assert not result.determined
    assert _cli(tmp_path, sc, log) == 4
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert [line for line in lines if line.startswith("WARNING: r2 = ")]
    assert [line for line in lines if line.startswith("WARNING: b = 500 in [10, 500], a = 1 ")]
    assert "WARNING" not in captured.out  # the message line keeps the first line only
    saved = json.loads((tmp_path / "out" / "estimation.json").read_text())
    assert saved["fit"]["r2"] == pytest.approx(result.fit["r2"], rel=1e-12)


def test_a_clean_noisy_log_fits_and_its_ci95_contains_the_truth(trajectory, tmp_path):
    # Noise std 1e-3 on every y (y spans 0.37), y_0 included: the model starts from the
    # noisy y_0, whose error the interval includes (fit_quality). Measured over noise
    # seeds 0..11: r2 >= 0.9998, all 12 intervals of b and of a contain the truth,
    # |b_hat - 133| / stderr <= 1.2; seed 0 gives b = 132.6 +- 5.0.
    log = _log(trajectory, tmp_path / "noisy.csv", noise=1e-3, seed=0)
    result = smcde.estimate(_liu(), data=log)
    assert result.fit["r2"] >= 0.99
    assert result.fit["rmse"] == pytest.approx(1e-3, rel=0.1)  # the noise std
    assert result.uncertainty_method == "jacobian"
    for name, true in TRUE.items():
        lo, hi = result.uncertainty[name]["ci95"]
        assert lo < true < hi
        assert lo < result.x[name] < hi
    assert not result.warnings


def test_the_noisy_start_y0_is_what_widens_the_output_error_interval(trajectory, tmp_path):
    # Without the y_0 term the plain Gauss-Newton interval (stderr 0.40) misses b = 133
    # in 10 of the 12 seeds of the test above: the estimate is off by up to 9.6 (seed 8)
    # through the model's start x_1(0) = y_0 alone.
    log = _log(trajectory, tmp_path / "noisy.csv", noise=1e-3, seed=0)
    crit = build_criterion(_liu(), read_log(log, order=2))
    theta = np.array([132.616, 24.946])  # the estimate of seed 0
    with_start = fit_quality(crit, theta, np.zeros(1001))
    plain = fit_quality(dataclasses.replace(crit, residual_from_start=None), theta,
                        np.zeros(1001))
    assert plain.stderr[0] == pytest.approx(0.40, rel=0.05)
    assert with_start.stderr[0] == pytest.approx(4.97, rel=0.05)
    assert (with_start.dof, plain.dof) == (1001 - 3, 1001 - 2)


def test_fit_and_stderr_of_a_linear_fit_match_ordinary_least_squares():
    # Equation error Y = x2' = -a x2 + b u + noise: J is linear in (b, a), so the
    # Jacobian is the regressor matrix X and the textbook OLS formulas hold:
    # cov = s^2 (X^T X)^-1, s^2 = SSR / (N - k), r2 = 1 - SSR / SST.
    sc = smcde.load_scenario("liu-motor").with_values({
        "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
        "estimation.noise": 0.5})
    data = run_experiment(sc)
    crit = build_criterion(sc, data)
    theta, *_ = np.linalg.lstsq(crit.regressors, crit.target - crit.offset, rcond=None)
    quality = fit_quality(crit, theta, data.t)
    residual = crit.target - crit.offset - crit.regressors @ theta
    ssr, count = float(residual @ residual), len(residual)
    sst = float(np.sum((crit.target - crit.target.mean())**2))
    cov = ssr / (count - 2) * np.linalg.inv(crit.regressors.T @ crit.regressors)
    np.testing.assert_allclose(quality.stderr, np.sqrt(np.diag(cov)), rtol=1e-6)
    assert quality.r2 == pytest.approx(1 - ssr / sst, rel=1e-12)
    assert quality.rmse == pytest.approx(np.sqrt(ssr / count), rel=1e-12)
    assert quality.nrmse == pytest.approx(quality.rmse / np.ptp(crit.target), rel=1e-12)
    half = 1.9720 * quality.stderr  # t_{0.975} with 198 degrees of freedom (tables)
    np.testing.assert_allclose(quality.ci95, np.column_stack([theta - half, theta + half]),
                               rtol=1e-4)
    assert quality.dof == count - 2


def test_estimate_reports_fit_and_uncertainty_for_every_method():
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.noise": 0.05})
    results = {m: smcde.estimate(sc, method=m) for m in ("de", "pso", "lstsq")}
    for method, result in results.items():
        assert set(result.fit) == {"rmse", "nrmse", "r2"} and result.fit["r2"] > 0.99
        assert set(result.uncertainty) == {"b"}
        lo, hi = result.uncertainty["b"]["ci95"]
        assert lo < 23.0 < hi, method
        assert result.t.shape == result.measured.shape == result.predicted.shape == (200,)
        data = result.to_dict()
        assert data["uncertainty_method"] == "jacobian" and data["fit"] == result.fit
    np.testing.assert_allclose(results["de"].uncertainty["b"]["stderr"],
                               results["lstsq"].uncertainty["b"]["stderr"], rtol=1e-6)


def test_clean_data_have_r2_1_and_no_warning():
    result = smcde.estimate(smcde.load_scenario("paper-motor"))
    assert result.fit["r2"] == 1.0 and result.fit["rmse"] == 0.0
    assert result.uncertainty["b"]["stderr"] == 0.0
    assert result.message == "ran all 200 generations"


def test_milliseconds_need_a_coarse_step_for_the_plant():
    liu = Plant.from_scenario(smcde.load_scenario("liu-motor"))     # rho = 25 1/s
    motor = Plant.from_scenario(smcde.load_scenario("paper-motor"))  # f = 0: rho = 0
    for step, plant, expected in [(1.0, liu, True), (0.1, liu, False), (1.0, motor, False)]:
        t = np.arange(10) * step
        data = dataclasses.replace(_output_error_log(t), t=t)
        assert (milliseconds_evidence(data, plant) is not None) == expected, (step, plant)


def _output_error_log(t):
    from smcde.estimation.identification import OutputErrorData

    return OutputErrorData(t=t, u=np.zeros_like(t), y=np.zeros_like(t), x0=np.zeros(2),
                           assumed_zero=(), description="log")


def test_a_parameter_the_data_do_not_determine_is_an_error(tmp_path):
    """u only on the last row never acts (it is held after the last sample); t in 1e-300 s."""
    import numpy as np

    import smcde

    sc = smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 1.0, "estimation.parameters": {"b": [10.0, 500.0]},
         "estimation.generations": 20})
    r = smcde.simulate(sc)
    u = np.zeros_like(r.t)
    u[-1] = 0.2
    last = tmp_path / "last.csv"
    np.savetxt(last, np.column_stack([r.t, u, np.zeros_like(r.t)]), delimiter=",",
               header="t,u,y", comments="")
    tiny = tmp_path / "tiny.csv"
    np.savetxt(tiny, np.column_stack([np.arange(len(r.t)) * 1e-300, r.u, r.y]), delimiter=",",
               header="t,u,y", comments="")
    for path in (last, tiny):
        with pytest.raises(smcde.EstimationError, match=r"b cannot be identified from these "
                           r"data, J is flat in it"):
            smcde.estimate(sc, data=path)
