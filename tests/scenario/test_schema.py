"""The schema: every key known, every problem reported, expressions parsed once."""

from __future__ import annotations

from smcde.errors import Finding
from smcde.scenario.schema import KEYS, SECTIONS, validate

MINIMAL = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
           "controller": {"eta": 1.0}}


def test_minimal_scenario_gets_every_default():
    problems: list[Finding] = []
    values = validate(MINIMAL, problems)
    assert problems == []
    assert set(values) >= set(SECTIONS) | {"name", "description", "notes", "parsed"}
    assert values["plant"]["u_min"] == -1.0 and values["controller"]["c"] == (10.0, 1.0)
    assert values["simulation"]["substeps"] == "auto"
    assert set(values["parsed"]) == {"plant.f", "plant.disturbance", "reference.y_d",
                                     "reference.derivatives"}
    assert len(values["parsed"]["reference.derivatives"]) == 3


def test_every_section_lists_its_keys():
    assert set(KEYS) == set(SECTIONS)
    assert "allow_unstable_step" in KEYS["simulation"]


def test_problems_are_collected_not_raised():
    problems: list[Finding] = []
    validate({"plant": {"order": 2, "b": 0, "u_max": -1, "bogus": 1}}, problems)
    keys = {p.key for p in problems}
    assert {"plant.b", "plant.u_max", "plant.bogus", "reference.y_d", "controller.eta"} <= keys


def test_a_sample_count_that_overflows_names_the_key():
    for sim in ({"sample_time": 5e-324}, {"t_final": 1e308}):
        problems: list[Finding] = []
        validate({**MINIMAL, "simulation": sim}, problems)
        assert [p.key for p in problems] == ["simulation.t_final"]
        assert "at most 2e+07 samples (t_final / sample_time = inf" in problems[0].message
