"""The explorer (issue 31): sliders over one compiled Monte Carlo.

Every change (gain, seeds shown, base seed, reference, tuning) re-runs the *compiled*
simulation: the compile count stays 1, and a change that would recompile raises. The panel is
built (ipywidgets), the figure is a PNG in the panel, the table names the failures and the PG
drift, the gains come out as a ``--set`` line and a ``gains.json``. No timing is asserted (the
round trip is printed by the notebook test).
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

import mfacjax
from mfacjax import design as D
from mfacjax import ffdl
from mfacjax.explore import Explorer, slider_spec

#: ipywidgets is in the notebooks extra that the test install has (``make test``)

T = 0.5
K = 160


def _ship(seeds: int = 32, **kw) -> Explorer:
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    lim = dict(u_min=-35.0, u_max=35.0, du_max=5.0 * T)
    p = D.ship_params(
        loop, c.params(lam=0.02, rho=[0.5, 0.03], mu=5.0, eta=0.1, phi1=jnp.asarray([1.0, 0.0123]), **lim)
    )
    refs = {
        name: (loop.inputs(jnp.asarray(r)), r[:-1])
        for name, r in (
            ("20° step", D.ship_reference(K, T, heading=20.0)),
            ("40° step", D.ship_reference(K, T, heading=40.0)),
        )
    }
    return mfacjax.explore(
        loop,
        p,
        None,
        ["controller.lam", "controller.rho", "controller.pg.eta"],
        seeds=seeds,
        references=refs,
        labels={"y": "heading ψ [deg]", "u": "rudder δ [deg]"},
        **kw,
    )


@pytest.fixture(scope="module")
def ex() -> Explorer:
    return _ship()


def test_the_module_is_callable_and_builds_the_panel(ex):
    import ipywidgets as W

    assert callable(mfacjax.explore) and mfacjax.explore.Explorer is Explorer
    assert isinstance(ex.widget, W.VBox)
    sliders = ex._ui["sliders"]
    # a vector of unequal elements gets a slider per element (building the bench changes no gain)
    assert set(sliders) == {"controller.lam", "controller.rho.0", "controller.rho.1", "controller.pg.eta"}
    np.testing.assert_allclose([float(x) for x in ex.params.controller.rho], [0.5, 0.03], rtol=1e-6)
    assert isinstance(sliders["controller.lam"], W.FloatLogSlider)
    assert ex._ui["image"].value[:8] == b"\x89PNG\r\n\x1a\n"
    assert "failed 0/32" in ex._ui["table"].value and "PG drift" in ex._ui["table"].value
    assert ex.compiles == 1


def test_moving_a_slider_reruns_the_compiled_simulation(ex):
    before = np.asarray(ex.result.metrics["rmse"]).copy()
    png = ex._ui["image"].value
    seconds = ex.set("controller.lam", 0.2)
    assert seconds == ex.last_seconds and seconds > 0
    assert ex.compiles == 1
    assert not np.allclose(ex.result.metrics["rmse"], before)
    assert ex._ui["image"].value != png
    assert ex._ui["sliders"]["controller.lam"].value == pytest.approx(0.2)
    # the slider itself (what a user drags) does the same
    ex._ui["sliders"]["controller.pg.eta"].value = 0.3
    assert ex.values["controller.pg.eta"] == pytest.approx(0.3) and ex.compiles == 1
    assert float(ex.params.controller.pg.eta) == pytest.approx(0.3)


def test_seeds_and_reference_selectors_do_not_recompile(ex):
    ex.set_seeds(n=10)
    assert np.shape(ex.result.status) == (10,)
    a = np.asarray(ex.result.metrics["ise"]).copy()
    ex.set_seeds(seed=7)
    assert not np.allclose(ex.result.metrics["ise"], a)
    ex._ui["reference"].value = "40° step"
    assert ex.reference_name == "40° step" and float(np.max(ex.result.trajectory["y"])) > 25.0
    ex.set_seeds(n=32, seed=0)
    ex.set_reference("20° step")
    assert ex.compiles == 1
    with pytest.raises(ValueError, match=r"seeds shown\) must be an integer in \[1, 32\]"):
        ex.set_seeds(n=33)
    with pytest.raises(ValueError, match="reference must be one of"):
        ex.set_reference("nope")


def test_values_are_range_checked_by_path(ex):
    with pytest.raises(ValueError, match=r"controller\.pg\.eta.*\(0, 1\]"):
        ex.set("controller.pg.eta", 1.5)
    with pytest.raises(ValueError, match="has no slider"):
        ex.set("controller.pg.mu", 1.0)
    # η on its floor: the table warns that the controller is fixed-gain
    ex.set("controller.pg.eta", 1e-4)
    assert "warning" in ex._ui["table"].value and "FIXED-GAIN" in ex._ui["table"].value
    ex.set("controller.pg.eta", 0.1)
    assert "warning" not in ex._ui["table"].value
    # a value beyond the slider's span widens the slider
    ex.set("controller.lam", 50.0)
    assert ex._ui["sliders"]["controller.lam"].value == pytest.approx(50.0)
    ex.set("controller.lam", 0.02)


def test_a_change_that_would_recompile_raises():
    e = _ship(seeds=8)
    xs, ref = e.references["20° step"]
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    e.references["longer"] = (loop.inputs(jnp.asarray(D.ship_reference(K + 10, T))), None)
    with pytest.raises(RuntimeError, match="recompiled"):
        e.set_reference("longer")
    with pytest.raises(ValueError, match="references must share one shape"):
        Explorer(
            loop,
            e.params0,
            None,
            ["controller.lam"],
            seeds=4,
            build_widget=False,
            references={"a": (xs, ref), "b": e.references["longer"]},
        )


def test_gains_out_as_set_line_and_gains_json(ex, tmp_path):
    line = ex.set_line()
    assert line.startswith("--set controller.lam=") and "--set controller.rho.1=0.03" in line
    g = json.loads(ex.gains_json())
    assert set(g["gains"]) == set(ex.paths)
    from mfacjax.tuning import with_gains

    p = with_gains(ex.params0, g["gains"])  # what --gains FILE does
    assert float(p.controller.lam) == pytest.approx(ex.values["controller.lam"], rel=1e-6)
    path = ex.save_gains(str(tmp_path / "gains.json"))
    with open(path) as f:
        assert json.loads(f.read()) == g
    ex._ui["copy_set"].click()
    assert ex._ui["text"].value == line


def test_tune_button_moves_the_sliders_without_recompiling_the_bench():
    e = _ship(seeds=16, train_seeds=8, tune_steps=2)
    start = dict(e.values)
    e._ui["tune"].click()
    assert e.values != start and "tuned: cost" in e._ui["status"].value
    assert e._ui["sliders"]["controller.lam"].value == pytest.approx(e.values["controller.lam"])
    assert e.compiles == 1


def test_a_vector_of_equal_elements_shares_one_slider():
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p = D.ship_params(loop, c.params(rho=0.4))
    e = Explorer(
        loop, p, loop.inputs(jnp.asarray(D.ship_reference(40, T))), ["controller.rho"], seeds=2, build_widget=False
    )
    assert e.paths == ["controller.rho.*"]
    e.set("controller.rho.*", 0.2)
    assert [float(x) for x in e.params.controller.rho] == pytest.approx([0.2, 0.2])


def test_slider_spec_log_where_positive_linear_otherwise():
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p = D.ship_params(loop, c.params(lam=0.02, eta=0.5))
    s = slider_spec(p, "controller.lam")
    assert s.log and s.lo == pytest.approx(2e-4) and s.hi == pytest.approx(2.0)
    e = slider_spec(p, "controller.pg.eta")
    assert e.log and e.hi == 1.0  # the closed bound of (0, 1]
    k = slider_spec(p, "plant.K")  # K has no sign constraint: linear
    assert not k.log and k.lo < 0 < k.hi
    with pytest.raises(ValueError, match="span of 'controller.lam' must be"):
        slider_spec(p, "controller.lam", span=(1.0, 0.5))
