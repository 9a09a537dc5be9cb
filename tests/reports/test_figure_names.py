"""Every study figure takes its axis labels from ``[names]`` (issue 28, point 6): the
compensation, Monte-Carlo and tune figures once wrote "u", "|y - y_d|" and "t [s]"."""

from __future__ import annotations

import pytest

import smcde
from smcde.reports.compensation_plots import figure_overlay
from smcde.reports.compensation_report import figure_sampled, figure_study
from smcde.reports.study_plots import (
    _before_after_figure,
    _histograms_figure,
    _worst_cases_figure,
)

from ..conftest import short

NAMES = {"names.states": ["angle", "speed"], "names.units": ["rad", "rad/s"],
         "names.input": "voltage", "names.input_unit": "V", "names.time_unit": "sec"}


@pytest.fixture(scope="module")
def named():
    return short("liu-motor", 0.3).with_values(NAMES)


def _labels(fig) -> list[str]:
    return [text for ax in fig.axes for text in (ax.get_xlabel(), ax.get_ylabel()) if text]


def test_compensation_figures_use_the_names(named):
    study = smcde.compare_compensation(named, distributions=[
        smcde.parse_vary("b=uniform(120,140)")], samples=2)
    labels = _labels(figure_study(study))
    assert set(labels) == {"|y - y_d| [rad]", "u (voltage) [V]", "compensation state",
                           "t [sec]"}
    assert "max_abs_tracking_error_second_half [rad]" in _labels(figure_sampled(study))
    runs = {"on": smcde.simulate(named), "off": smcde.simulate(named.with_values(
        {"controller.compensation": "none"}))}
    assert set(_labels(figure_overlay(runs, "t"))) == {
        "|y - y_d| [rad]", "u (voltage) [V]", "lambda_1 [rad]", "t [sec]"}


def test_montecarlo_figures_use_the_names(named):
    result = smcde.montecarlo(named, [smcde.parse_vary("b=uniform(120,140)")], 6, rng=1)
    labels = _labels(_histograms_figure(result))
    assert "max_abs_tracking_error_second_half [rad]" in labels
    assert "rms_tracking_error [rad]" in labels and "control_total_variation [V]" in labels
    worst = _worst_cases_figure(result)
    assert "max |y - y_d|, second half [rad]" in _labels(worst)


def test_the_tune_figure_uses_the_names(named):
    result = smcde.tune(named.with_values({"tune.bounds": {"eta": [5.0, 20.0]},
                                           "tune.population": 5, "tune.generations": 1}))
    assert set(_labels(_before_after_figure(result))) == {"|y - y_d| [rad]",
                                                          "u (voltage) [V]", "t [sec]"}


def test_without_names_no_unit_is_invented():
    result = smcde.montecarlo(short("liu-motor", 0.2), [smcde.parse_vary(
        "b=uniform(120,140)")], 4, rng=1)
    labels = _labels(_histograms_figure(result))
    assert labels and all("[" not in label for label in labels)


@pytest.fixture(scope="module")
def estimated(named):
    sc = named.with_values({"estimation.formulation": "equation-error",
                            "estimation.population": 6, "estimation.generations": 2,
                            "estimation.samples": 60,
                            "estimation.parameters": {"b": [100.0, 200.0]}})
    return sc, smcde.estimate(sc)


@pytest.mark.parametrize(("form", "signal"), [("output-error", "[rad]"),
                                             ("equation-error", "[rad/s/sec]")])
def test_the_estimation_figure_uses_the_names(estimated, form, signal):
    import dataclasses

    from smcde.reports.estimation_plots import figure_estimation

    sc, result = estimated
    result = dataclasses.replace(result, form=form)  # the labels follow the form alone
    labels = _labels(figure_estimation(result, sc.names))
    # output error fits y = x_1 (rad); equation error x_2' (x_2 in rad/s, per sec)
    assert f"output {signal}" in labels and f"residual {signal}" in labels
    assert "t [sec]" in labels
    assert "output" in _labels(figure_estimation(result))  # without names: as before
