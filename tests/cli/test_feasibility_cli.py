"""``smcde feasibility``: the report, and the verdict as the exit status (0 / 3 / 4)."""

from __future__ import annotations

import pytest

from smcde.cli import main

from ..conftest import short


@pytest.mark.parametrize(
    ("name", "values", "status", "classification"),
    [("liu-motor", {}, 0, "FEASIBLE"),
     ("third-order", {}, 3, "NOT GUARANTEED"),
     ("paper-motor-feasible", {"controller__b_hat": 23.0}, 3, "NOT GUARANTEED"),
     ("paper-motor", {"controller__b_hat": 23.0}, 4, "INFEASIBLE")],
    ids=["feasible", "not-guaranteed", "saturates-while-sliding", "infeasible"],
)
def test_exit_status_follows_the_verdict(tmp_path, capsys, name, values, status,
                                         classification):
    path = tmp_path / f"{name}.toml"
    path.write_text(short(name, 20.0 if name != "third-order" else 15.0, **values).to_toml())
    assert main(["feasibility", str(path), "--details"]) == status
    out = capsys.readouterr().out
    assert f"classification                     {classification}" in out
    assert f"\n{classification}: " in out
    for field in ("required_u_min", "uncertainty_bound", "quasi_sliding_band",
                  "reaching_time", "sample_time_fits", "saturation_recovery_guaranteed"):
        assert f"\n{field} " in out
    # without --details: a table of the conditions and the verdict's first sentence
    assert main(["feasibility", str(path)]) == status
    short_out = capsys.readouterr().out
    lines = short_out.splitlines()
    assert len(lines) <= 16 and max(map(len, lines)) <= 200, short_out
    assert lines[0].split() == ["condition", "holds", "numbers"]
    assert f"\n{classification}: " in short_out and "quasi_sliding_band" not in short_out


def test_the_table_shows_each_condition_as_the_report_has_it(tmp_path, capsys):
    """Each row's yes/NO is the report's own field (the sufficient conditions), and the
    count of failing rows is printed."""
    import smcde
    from smcde.analysis.feasibility_text import SUFFICIENT

    sc = short("paper-motor-feasible", 20.0, controller__b_hat=23.0)
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    main(["feasibility", str(path)])
    out = capsys.readouterr().out
    report = smcde.feasibility(sc).to_dict()
    rows = [line for line in out.splitlines()[1:] if "  yes  " in line or "  NO  " in line]
    assert len(rows) == 2 + len(SUFFICIENT)
    expected = [report["required_exceeds_limit_fraction"] == 0 and
                report["actual_exceeds_limit_fraction"] == 0,
                not report["disturbance_bound_understated"],
                *(bool(report[k]) for k in SUFFICIENT)]
    assert ["  yes  " in row for row in rows] == expected
    fails = expected.count(False)
    assert f"({fails} of {len(rows)} conditions fail;" in out
    assert f"peak v of the transient {report['peak_transient_control']:.4g}" in out
