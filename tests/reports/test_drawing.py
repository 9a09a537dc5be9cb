"""Figures drawn ahead in worker processes: the same bytes, a failure a warning."""

from __future__ import annotations

import os

import pytest

import smcde
from smcde.errors import FigureWarning
from smcde.reports.drawing import Drawing
from smcde.reports.plots import figure_error, save_figure
from smcde.runtime.processes import process_pool

from ..conftest import short


def _fails(result):
    raise ValueError("no axes today")


def _dies(result):
    os._exit(7)


@pytest.fixture(scope="module")
def result():
    return smcde.simulate(short("paper-motor-feasible", 0.5, controller__b_hat=23.0))


@pytest.mark.figures
def test_a_figure_drawn_in_a_worker_is_the_one_drawn_here(tmp_path, result):
    save_figure(figure_error(result), tmp_path / "here.png")
    with process_pool(2) as pool:
        drawing = Drawing(pool)
        drawing.submit(tmp_path / "there.png", figure_error, result)
        assert drawing.write(tmp_path / "there.png", figure_error, result) == \
            [tmp_path / "there.png"]
    assert (tmp_path / "there.png").read_bytes() == (tmp_path / "here.png").read_bytes()


def test_a_figure_not_submitted_is_drawn_when_written(tmp_path, result):
    drawing = Drawing()  # no executor: drawn here
    drawing.submit(tmp_path / "e.png", _fails, result)  # nothing to do without one
    assert drawing.write(tmp_path / "e.png", figure_error, result) == [tmp_path / "e.png"]
    assert (tmp_path / "e.png").stat().st_size > 0


@pytest.mark.parametrize(("make", "reason"), [
    (_fails, r"ValueError: no axes today"),
    (_dies, r"BrokenProcessPool: "),
], ids=["raises", "worker-dies"])
def test_a_figure_that_fails_in_a_worker_is_a_warning(tmp_path, result, make, reason):
    with process_pool(2) as pool:
        drawing = Drawing(pool)
        drawing.submit(tmp_path / "bad.png", make, result)
        with pytest.warns(FigureWarning, match=rf"bad\.png not drawn \({reason}"):
            assert drawing.write(tmp_path / "bad.png", figure_error, result) == []
    assert not list(tmp_path.iterdir())  # nothing half-written
