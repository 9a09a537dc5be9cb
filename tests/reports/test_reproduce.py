"""``smcde reproduce``: the paper's Section 4 end to end, run once for the whole module
(without figures: drawing them is tested once, on short runs, below)."""

from __future__ import annotations

import json
import math
import re

import pytest

from smcde.cli import main


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "r"
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["reproduce", "--out", str(out), "--repeats", "2", "--no-figures"]) == 0
    return out, buffer.getvalue()


def test_cli_prints_the_verdicts(reproduced):
    _, out = reproduced
    assert "paper-motor: b = 23, b_hat = 23" in out and "INFEASIBLE" in out


def test_report_and_files(reproduced):
    tmp_path, _ = reproduced
    text = (tmp_path / "REPORT.md").read_text()
    for heading in ("## What the runs show", "## Closed-loop metrics", "## Feasibility verdicts",
                    "## Estimation of b: DE against PSO", "## Unprinted choices and why"):
        assert heading in text
    assert "9.89 <= D = 10" in text and "does not hold for its own printed numbers" in text
    # issue 19 point 7: no unit after "never", no verdict word twice, short verdicts
    assert "never s" not in text and "never / never" not in text
    for word in ("FEASIBLE", "NOT GUARANTEED", "INFEASIBLE"):
        assert f"{word}: {word}" not in text
    verdicts = [line for line in text.splitlines() if line.startswith("- **paper-motor")]
    assert verdicts and max(len(line) for line in verdicts) < 1500
    assert "`reference.y_d` (paper-motor)" in text
    assert "`plant.u_max` (paper-motor-feasible)" in text
    for data in ("paper-motor/history.csv", "paper-motor/estimation.json",
                 "paper-motor/trajectory.csv", "paper-motor-feasible/metrics.json"):
        assert (tmp_path / data).stat().st_size > 0
    assert not list(tmp_path.rglob("*.png"))  # --no-figures
    est = json.loads((tmp_path / "paper-motor" / "estimation.json").read_text())
    assert set(est) >= {"x", "fun", "nfev", "nit", "method", "success", "message"}
    assert est["x"]["b"] == pytest.approx(23.0, rel=1e-9)
    metrics = json.loads((tmp_path / "paper-motor" / "metrics.json").read_text())
    assert metrics["run"]["b"] == 23.0 and metrics["run"]["b_hat_method"] == "de"
    comparison = json.loads((tmp_path / "comparison.json").read_text())
    assert {"summary", "threshold", "repeats", "names", "lstsq", "data", "seed"} <= set(comparison)


def _independent_paper_motor(b_hat: float, compensate: bool, t_final: float = 20.0) -> dict:
    """The printed motor's sampled loop in plain Python floats, written from the paper.

    x1' = x2, x2' = 23 u + 10 sin t; y_d = sin t; c = [10, 1]; eta = 10.5; sign
    switching; |u| <= 0.43; RK4 per 1 ms sample with d at the stage times; Eq. 11 with
    m = [5, 5] stepped by its closed-form zero-order hold (not scipy's expm).
    """
    ts, half, b, eta, m = 1e-3, 5e-4, 23.0, 10.5, 5.0
    e5 = math.exp(-m * ts)
    phi = ((e5, ts * e5), (0.0, e5))
    gamma = ((1 - e5 * (1 + m * ts)) / m**2, (1 - e5) / m) if compensate else (0.0, 0.0)
    x1 = x2 = l1 = l2 = 0.0
    count = int(round(t_final / ts)) + 1
    errors = []
    lam_max = 0.0
    for k in range(count):
        t = k * ts
        e0 = x1 - math.sin(t) - l1
        e1 = x2 - math.cos(t) - (-m * l1 + l2)
        s = 10.0 * e0 + e1
        sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        v = (-10.0 * e1 - math.sin(t) + m * m * l1 - 2 * m * l2 - eta * sw) / b_hat
        u = min(max(v, -0.43), 0.43)
        errors.append(x1 - math.sin(t))
        lam_max = max(lam_max, abs(l1))
        if k == count - 1:
            break
        d0, d1, d2 = 10 * math.sin(t), 10 * math.sin(t + half), 10 * math.sin(t + ts)
        k1 = (x2, b * u + d0)
        k2 = (x2 + half * k1[1], b * u + d1)
        k3 = (x2 + half * k2[1], b * u + d1)
        k4 = (x2 + ts * k3[1], b * u + d2)
        x1 += ts / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        x2 += ts / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        drive = b_hat * (u - v)
        l1, l2 = (phi[0][0] * l1 + phi[0][1] * l2 + gamma[0] * drive,
                  phi[1][1] * l2 + gamma[1] * drive)
    second = [abs(e) for k, e in enumerate(errors) if k * ts >= t_final / 2]
    return {"max_abs_tracking_error_second_half": max(second), "max_abs_lambda_1": lam_max}


def test_summary_has_both_compensations_and_matches_an_independent_simulation(reproduced):
    out, _ = reproduced
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["closed_loop"]) == {"paper-motor", "paper-motor-feasible"}
    for pair in summary["closed_loop"].values():
        assert set(pair) == {"paper", "none"}
        assert {"rms_tracking_error", "max_abs_tracking_error_second_half", "time_to_accuracy",
                "saturated_fraction", "max_abs_lambda_1", "mu"} <= set(pair["paper"])
        assert pair["none"]["max_abs_lambda_1"] == 0.0  # compensator off: lambda stays 0
    run = json.loads((out / "paper-motor" / "metrics.json").read_text())["run"]
    printed = summary["closed_loop"]["paper-motor"]
    for key, compensate in (("paper", True), ("none", False)):
        ref = _independent_paper_motor(run["b_hat"], compensate)
        # sign switching chatters: agreement to a fraction of a percent, not bit for bit
        assert printed[key]["max_abs_tracking_error_second_half"] == pytest.approx(
            ref["max_abs_tracking_error_second_half"], rel=5e-3)
    # the measured claim: with the paper's compensator the printed motor tracks worse
    assert printed["paper"]["max_abs_tracking_error_second_half"] > \
        2 * printed["none"]["max_abs_tracking_error_second_half"]
    long = summary["long_horizon"]
    assert long["t_final"] == 200.0 and len(long["max_abs_tracking_error"]["paper"]) == 10


def test_report_states_the_compensator_comparison_and_the_kind_of_problem(reproduced):
    out, _ = reproduced
    text = (out / "REPORT.md").read_text()
    assert "paper-motor: Eq. 11 on / off." in text
    assert re.search(r"\| paper-motor \| max_abs_tracking_error_second_half \| 2\.0\d* \| "
                     r"0\.51\d* \| off \|", text)
    assert "J is quadratic in the parameters here (one unknown" in text
    assert "Two unknowns (b and tau of liu-motor" in text
    assert "forced by the limit, not by the controller" not in text
    assert (out / "paper-motor" / "without-compensator" / "metrics.json").exists()
    assert (out / "harder-identification" / "comparison.json").exists()


def test_report_has_the_compensation_table_of_the_printed_motor(reproduced):
    out, _ = reproduced
    text = (out / "REPORT.md").read_text()
    assert "## Which law and compensation track best (`smcde compensation`)" in text
    data = json.loads((out / "compensation" / "compensation.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["compensation"] == data
    assert len(data["variants"]) == 10
    crit = {(v["law"], v["compensation"]): v["metrics"][data["criterion"]]
            for v in data["variants"]}
    best = min(crit, key=lambda k: crit[k] if crit[k] is not None else math.inf)
    assert data["best"] == {"law": best[0], "compensation": best[1]}
    # the table says where the paper's design ranks, with its number
    paper = crit[("smc", "paper")]
    assert re.search(rf"the paper's design \(smc / paper\) ranks \d+ of 10 \({paper:.3g}\)",
                     text)
    # the estimate of the closed-loop runs is the study's (all else equal)
    closed = summary["closed_loop"]["paper-motor"]["paper"]
    assert crit[("smc", "paper")] == closed["max_abs_tracking_error_second_half"]


#: every figure ``smcde reproduce`` draws, relative to its folder
FIGURES = ("fig3_convergence.png", "harder-identification/fig3_convergence.png",
           "paper-motor/fig4_control.png", "paper-motor/fig5_output.png",
           "paper-motor/fig6_speed.png", "paper-motor/fig7_3d.png",
           "paper-motor/tracking_error.png", "paper-motor/compensation.png",
           "paper-motor-feasible/fig7_3d.png", "paper-motor-feasible/compensation.png",
           "paper-motor-long.png", "compensation/compensation.png")


def _no_figure(*args):
    """A figure maker that fails (module level: a worker process can import it)."""
    raise ValueError("failing on purpose, in a worker process")


#: wall times measured per optimiser run: the only numbers that differ between two runs
WALL = re.compile(r'("(median_)?wall_time": )[0-9.e-]+|(\| median wall time per run \[s\] '
                  r'\|)[^\n]*')


def _contents(folder):
    """Every file under ``folder`` but smcde's bookkeeping, wall times blanked."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.name.startswith(".smcde"):
            data = path.read_bytes()
            if path.suffix in (".json", ".md"):
                data = WALL.sub(lambda m: (m.group(1) or m.group(3)) + "~", data.decode())
            out[path.relative_to(folder).as_posix()] = data
    return out


@pytest.mark.figures
def test_reproduce_draws_every_figure_on_short_runs(tmp_path, monkeypatch):
    """The figures of a reproduction (short runs, so that drawing is what is tested), in
    this process and in two worker processes: the same files, byte for byte (wall times
    aside); a figure that fails in a worker is a warning and every other file is there.
    The second reproduction writes the first one's runs, so that only the drawing differs."""
    from smcde.errors import FigureWarning
    from smcde.reports import reproduce as writer
    from smcde.studies import reproduce as study

    loaded = study.load_scenario
    monkeypatch.setattr(study, "load_scenario", lambda name: loaded(name).with_values(
        {"simulation.t_final": 1.0, "estimation.generations": 5}))
    monkeypatch.setattr(study, "LONG_HORIZON", 2.0)
    monkeypatch.setattr(study, "WINDOW", 1.0)
    written = writer.reproduce(tmp_path / "r", repeats=1, workers=1)
    for name in FIGURES:
        data = (tmp_path / "r" / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000, name
    assert written.report.is_file() and written.results.long_horizon.t_final == 2.0
    serial = _contents(tmp_path / "r")
    assert len([n for n in serial if n.endswith(".png")]) == 18

    figures = writer._figures
    failing = "paper-motor/fig5_output.png"

    def one_fails(rep, out):  # what the workers are given to draw
        return [(path, _no_figure, *args) if path == out / failing else (path, make, *args)
                for path, make, *args in figures(rep, out)]

    monkeypatch.setattr(writer, "_figures", one_fails)
    # the runs are the serial half's (seeds in worker processes give the same comparison:
    # tests/estimation/test_comparison.py); what is drawn in the workers is tested here
    pools = []

    def the_same_runs(*, repeats, progress, executor):
        pools.append(executor)
        return written.results

    monkeypatch.setattr(writer, "run_reproduction", the_same_runs)
    with pytest.warns(FigureWarning, match=r"fig5_output\.png not drawn \(ValueError: "
                                           r"failing on purpose, in a worker process\)"):
        writer.reproduce(tmp_path / "p", repeats=1, workers=2)
    assert len(pools) == 1 and pools[0] is not None
    parallel = _contents(tmp_path / "p")
    assert set(parallel) == set(serial) - {failing}
    assert parallel == {k: v for k, v in serial.items() if k != failing}
