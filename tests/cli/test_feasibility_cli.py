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
    assert main(["feasibility", str(path)]) == status
    out = capsys.readouterr().out
    assert f"classification                     {classification}" in out
    assert f"\n{classification}: " in out
    for field in ("required_u_min", "uncertainty_bound", "quasi_sliding_band",
                  "reaching_time", "sample_time_fits", "saturation_recovery_guaranteed"):
        assert f"\n{field} " in out
