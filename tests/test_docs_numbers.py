"""Numbers the documentation states about runs are the ones the tool computes (issue 19
point 7).

Each test reads the number out of the sentence of the page that holds it and computes it
again: the paper motor with and without Eq. 11 over 20 s and 200 s (per 20-s window;
docs/design.md, "Decisions where the paper is silent or wrong"), and the Chen-Ge-Ren
rho-term comparison of benchmarks/chen_ge_ren_rho.py (docs/compensation.md).
``b_hat = 23`` is the value the paper motor's own estimation finds (J = 0); fixing it
skips that DE.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

import smcde

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _page(name: str) -> str:
    """A page's text with its line breaks and runs of blanks as single spaces."""
    return " ".join((DOCS / name).read_text(encoding="utf-8").split())


DESIGN, COMPENSATION = _page("design.md"), _page("compensation.md")
#: every page a reader reads: the front page and the documentation's own pages
EVERY_PAGE = " ".join([" ".join((ROOT / "README.md").read_text(encoding="utf-8").split()),
                       *(_page(p.name) for p in sorted(DOCS.glob("*.md")))])


def _motor(name="paper-motor", **values):
    return smcde.load_scenario(name).with_values({"controller.b_hat": 23.0, **values})


def _number(pattern: str, page: str = DESIGN) -> list[str]:
    found = re.search(pattern, page)
    assert found, f"the page no longer says {pattern!r}"
    return list(found.groups())


def _second_half(scenario) -> float:
    return smcde.compute_metrics(smcde.simulate(scenario)).max_abs_tracking_error_second_half


def test_the_second_half_with_and_without_eq_11():
    paper, none = _number(r"max \|y - y_d\| over the second half is (\S+) with Eq\. 11 "
                          r"and (\S+) without it")
    feasible, feasible_none = _number(r"on `paper-motor-feasible` it is (\S+) against (\S+) ")
    for text, name, comp in ((paper, "paper-motor", "paper"), (none, "paper-motor", "none"),
                             (feasible, "paper-motor-feasible", "paper"),
                             (feasible_none, "paper-motor-feasible", "none")):
        value = _second_half(_motor(name, **{"controller.compensation": comp}))
        assert float(f"{value:.3g}") == float(text), (name, comp, value)  # 3 digits stated


def test_the_200_s_windows_with_and_without_eq_11():
    windows = _number(r"declines slowly to \S+ in 180-200 s \(([^)]*)\)")[0].split(", ")
    peak, at, last = _number(r"rises to a peak of (\S+) in (\S+) s and then declines "
                             r"slowly to (\S+) in 180-200 s")
    (without,) = _number(r"while without it is (\S+) in every window")

    def maxima(comp):
        r = smcde.simulate(_motor(**{"simulation.t_final": 200.0,
                                     "controller.compensation": comp}))
        err, k = np.abs(r.tracking_error), np.arange(len(r.t))
        per = 20000  # samples of 20 s at Ts = 1 ms; [a, a + 20) s, the last one closed
        assert r.problem.sample_time == 1e-3 and len(r.t) == 10 * per + 1
        return [float(np.max(err[(k >= i * per) & (k < (i + 1) * per + (i == 9))]))
                for i in range(10)]

    got = maxima("paper")
    assert [f"{v:.3g}" if v < 10 else f"{v:.1f}" for v in got] == \
        [w if float(w) < 10 else f"{float(w):.1f}" for w in windows]
    top = int(np.argmax(got))
    assert (f"{got[top]:.3g}", at, f"{got[-1]:.3g}") == (peak, f"{20 * top}-{20 * top + 20}",
                                                         last)
    assert all(b <= a for a, b in zip(got[top:], got[top + 1:]))  # "declines"
    assert {f"{v:.2g}" for v in maxima("none")} == {without}


def test_the_chen_ge_ren_rho_comparison():
    spec = importlib.util.spec_from_file_location(
        "chen_ge_ren_rho", ROOT / "benchmarks" / "chen_ge_ren_rho.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main([])
    assert out["loop_equals_simulate"]
    base, base_xi, previous, previous_xi, current, current_xi = _number(
        r"is (\S+) without the rho term \(max \|xi\| (\S+)\), (\S+) with the rho of the "
        r"last xi update \(max \|xi\| (\S+)\), and (\S+) with rho from the last deficit over "
        r"the current xi\^2 \(max \|xi\| (\S+)\)", COMPENSATION)
    for key, crit, xi in (("kappa_only", base, base_xi),
                          ("kappa_plus_rho_previous", previous, previous_xi),
                          ("kappa_plus_rho_current", current, current_xi)):
        run = out[key]
        assert run["finite"], key
        assert (f"{run['criterion']:.3g}", f"{run['max_abs_xi']:.3g}") == (crit, xi), key
    assert "every variant runs to the end" in COMPENSATION


@pytest.mark.parametrize("claim", ["overflowed within 0.03 s", "keeps growing"])
def test_the_words_that_did_not_reproduce_are_gone(claim):
    assert claim not in EVERY_PAGE


@pytest.mark.parametrize(("ts", "text"), [(1e-3, "1 ms"), (5e-3, "5 ms")])
def test_the_implicit_law_with_its_disturbance_estimate_on_the_motor(ts, text):
    """docs/implicit-law.md, section 10: the implicit sign law without and with the
    one-sample disturbance estimate (alpha = 1 and 0.5), max |y - y_d| over the second
    half on paper-motor-feasible over 10 s (3 digits stated)."""
    page = _page("implicit-law.md")
    stated = _number(rf"\| paper-motor-feasible \| {text} \| TV \S+, (\S+) \| TV \S+, (\S+) "
                     r"\| TV \S+, (\S+) \| [\d ]+x \|", page)
    base = {"simulation.t_final": 10.0, "simulation.sample_time": ts,
            "controller.compensation": "paper", "controller.discretization": "implicit"}
    for value, extra in zip(stated, ({}, {"controller.disturbance_estimate": "one-sample"},
                                     {"controller.disturbance_estimate": "one-sample",
                                      "controller.disturbance_estimate_gain": 0.5})):
        got = _second_half(_motor("paper-motor-feasible", **base, **extra))
        assert float(f"{got:.3g}") == float(value), (extra, got)
