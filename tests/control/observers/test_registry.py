"""The observer registry: one declaration per observer code, the rest of the package asks it.

The expectations are written out here from the observers' rules (docs/observers.md), not
read from the declarations: the state each observer keeps, which gains it uses, which
estimate d, which the feasibility report can bound from the sensor alone.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import smcde
from smcde.control.observers.registry import DECLARATIONS, declaration, owner_of_gain
from smcde.scenario.codes import OBSERVER_GAINS, Observer

SRC = Path(smcde.__file__).resolve().parent

#: observer -> (state entries for n, m, r; gains; estimates d; x_hat linear in measurements)
EXPECTED = {
    Observer.NONE: (lambda n, m, r: 0, (), False, True),
    Observer.FINITE_DIFFERENCE: (lambda n, m, r: n * m, (), False, True),
    Observer.LEVANT: (lambda n, m, r: n, ("observer_lipschitz",), False, False),
    Observer.HIGH_GAIN: (lambda n, m, r: n, ("observer_epsilon",), False, False),
    Observer.EXTENDED_KALMAN: (lambda n, m, r: (n + r) * (n + r + 1),
                               ("observer_process_noise", "observer_measurement_noise"),
                               True, False),
}


def test_every_code_is_declared_once_in_code_order():
    assert tuple(d.code for d in DECLARATIONS) == tuple(Observer)


@pytest.mark.parametrize("code", list(Observer), ids=lambda c: c.key)
def test_a_declaration_says_what_the_observer_is(code):
    size, gains, disturbance, linear = EXPECTED[code]
    own = declaration(code)
    assert declaration(code.key) is own
    assert own.key == code.key
    assert set(own.gains) == set(gains)
    assert own.estimates_disturbance is disturbance
    assert own.linear is linear
    assert own.uses_gradient is disturbance  # only the Kalman filter linearises f-hat
    assert (own.gain_vector is not None) is (code == Observer.HIGH_GAIN)
    for n, m, r in ((1, 1, 1), (2, 1, 2), (3, 2, 1), (4, 3, 2)):
        assert own.state_size(n, m, r) == size(n, m, r)


def test_each_observer_gain_of_the_scenario_has_one_owner():
    owners = {name: owner_of_gain(name).code for name in OBSERVER_GAINS}
    assert owners == {"observer_epsilon": Observer.HIGH_GAIN,
                      "observer_lipschitz": Observer.LEVANT,
                      "observer_process_noise": Observer.EXTENDED_KALMAN,
                      "observer_measurement_noise": Observer.EXTENDED_KALMAN}
    declared = [name for d in DECLARATIONS for name in d.gains]
    assert sorted(declared) == sorted(OBSERVER_GAINS)  # none twice, none undeclared
    with pytest.raises(KeyError, match="'observer_x' is no observer's gain"):
        owner_of_gain("observer_x")


def test_an_unknown_observer_is_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="'kalman': expected one of none, finite-difference"):
        declaration("kalman")


#: the observer kinds by code member or scenario value (quoted or in backquotes)
KINDS = re.compile(r"\b(FINITE_DIFFERENCE|LEVANT|HIGH_GAIN|EXTENDED_KALMAN)\b"
                   r"|[\"'`](finite-difference|levant|high-gain|extended-kalman)[\"'`]")


def test_the_observer_kinds_are_named_in_their_modules_the_registry_and_the_codes_only():
    named = {str(path.relative_to(SRC)) for path in SRC.rglob("*.py")
             if KINDS.search(path.read_text(encoding="utf-8"))}
    assert named == {"scenario/codes.py", "control/observers/registry.py",
                     "control/observers/finite_difference.py", "control/observers/levant.py",
                     "control/observers/high_gain.py",
                     "control/observers/extended_kalman.py"}
