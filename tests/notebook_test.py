"""A run in a notebook: result.plot(), its HTML summary and to_xarray()."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mfsmc
from mfsmc import ModelFreeSMC, Plant, Sine, simulate


def springs(t, X):  # type: ignore[no-untyped-def]
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -X[2])


@pytest.fixture(scope="module")
def one() -> mfsmc.SimulationResult:
    return simulate(mfsmc.mck_linear(), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), 4.0, 1e-3)


@pytest.fixture(scope="module")
def two() -> mfsmc.MultiChannelResult:
    plant = Plant(order=(2, 2), drift=springs, gain=[[0.5, 0.0], [0.0, 0.5]])
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=[[0.5, 0.0], [0.0, 0.5]])
    return simulate(plant, law, [Sine(), Sine(amplitude=0.2)], 4.0, 1e-3, actuator=[None, mfsmc.Actuator(limits=(-0.05, 0.05))])


def test_plot_draws_x_against_x_d_the_error_after_settling_and_u(one: mfsmc.SimulationResult) -> None:
    fig = one.plot()
    x, e, u = fig.axes
    assert [line.get_label() for line in x.get_lines()] == ["x_d", "x"]
    t_err = e.get_lines()[0].get_xdata()
    assert t_err.min() >= one.settle - 1e-9 and "tracked" in e.get_title()
    assert [ln.get_ydata()[0] for ln in e.get_lines()[1:]] == [-one.metrics["tolerance"], one.metrics["tolerance"]]
    assert np.max(np.abs(u.get_lines()[0].get_ydata())) == pytest.approx(one.metrics["u_max"])  # min–max keeps the peak


def test_plot_of_many_channels_has_a_row_each_and_says_which_failed(two: mfsmc.MultiChannelResult) -> None:
    fig = two.plot()
    assert len(fig.axes) == 6
    assert "tracked" in fig.axes[1].get_title() and "failed" in fig.axes[4].get_title()


def test_a_run_that_recorded_nothing_cannot_be_plotted() -> None:
    r = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 1.0, 1e-3, record_every=0)
    with pytest.raises(ValueError, match="recorded no sample"):
        r.plot()


def test_the_html_summary_holds_the_verdict_and_the_metrics_escaped(one: mfsmc.SimulationResult,
                                                                    two: mfsmc.MultiChannelResult) -> None:  # fmt: skip
    page = one._repr_html_()
    assert page.startswith("<table>") and "tracked (tolerance 0.2)" in page and "switching=&#x27;sign&#x27;" in page
    assert f"{one.metrics['max_abs_error'][0]:.3g}" in page
    many = two._repr_html_()
    assert "failed: did not track" in many and "1: " in many and "2: 0.287" in many and "&lt;" not in many[:10]


def test_to_xarray_has_time_as_coordinate_every_column_and_the_settings(one: mfsmc.SimulationResult,
                                                                        two: mfsmc.MultiChannelResult) -> None:  # fmt: skip
    ds = one.to_xarray()
    assert ds["t"].attrs["units"] == "s" and ds.sizes["t"] == len(one.t)
    for name, values in one.columns().items():
        np.testing.assert_array_equal(ds[name].values, values)
    assert ds.attrs["ts"] == 1e-3 and ds.attrs["plant"] == "mck-linear"
    assert json.loads(ds.attrs["metrics"]) == json.loads(json.dumps(one.metrics))
    many = two.to_xarray()
    assert many["x1_2"].attrs["long_name"] == "x^(1), channel 2" and many["u_2"].values.max() <= 0.05
