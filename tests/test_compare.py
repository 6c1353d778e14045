"""Horizons planned from the path (refused / warned before a run), the built-in feasible paths, and
``mfacjax compare``: the per-cell paired statistic, the files and the refusals."""

from __future__ import annotations

import contextlib
import io
import json
import math
import warnings

import numpy as np
import pytest
from scipy import stats as st

from mfacjax import scenarios
from helpers import refused

from mfacjax.cli import main
from mfacjax.scenarios import HorizonWarning
from mfacjax.scenarios.lv2 import PATH_NAMES, PATHS, check_feasible, lv2, named_path
from mfacjax.studies.compare import Cell, CompareArrays, cells_of
from mfacjax.studies.montecarlo import Batch


# ----------------------------------------------------------------------------- horizons
def test_the_default_horizon_is_planned_from_the_path():
    """4200 steps (420 s) for the default path, the planned rule for the others, and every planned
    horizon at least the minimum; ``steps=`` given is kept."""
    assert lv2().steps == 4200 and lv2().horizon.planned_steps == 4200
    for name in PATH_NAMES:
        sc = lv2(path=name)
        h = sc.horizon
        assert sc.steps == h.planned_steps >= h.minimum_steps
        assert h.minimum_steps == math.ceil(h.path_length_m / (h.cruise_speed_mps * 0.1))
        assert h.planned_steps * 0.1 >= 1.25 * h.path_length_m / h.cruise_speed_mps + 15.0
    assert lv2(path="long").steps > 6000  # 861 m: the fixed 420 s could not finish it
    assert lv2(path="long", steps=9000).steps == 9000


def test_the_horizon_check_refuses_a_path_too_long_for_steps(tmp_path):
    """``demo --path long --steps 4200``: refused before anything runs, naming --steps and the
    minimum; the library check raises by name, warns between the minimum and the planned horizon,
    and is silent at the planned one."""
    sc = lv2(path="long")
    err = refused(["demo", "--path", "long", "--steps", "4200", "--seeds", "2", "--out", str(tmp_path / "o")])
    assert "--steps" in err and f">= {sc.horizon.minimum_steps}" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match=f"steps .*>= {sc.horizon.minimum_steps}"):
        sc.check_steps(4200)
    with pytest.warns(HorizonWarning, match="not_completed"):
        sc.check_steps(4200, allow_short=True)
    with pytest.warns(HorizonWarning, match="shorter than the planned"):
        sc.check_steps(sc.horizon.minimum_steps + 10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc.check_steps()  # the planned horizon: no warning
        scenarios.get("benchmark").check_steps(5)  # no path: nothing to check


def test_the_builtin_paths_are_feasible_and_named():
    """One table: names derived from it, the default path first, every path feasible for the
    vehicle; a sharp corner is not; an unknown name is refused naming the table."""
    assert PATH_NAMES == tuple(p.name for p in PATHS) and PATH_NAMES[0] == "lv2" and len(PATHS) >= 3
    assert named_path("lv2") == lv2().waypoints
    for p in PATHS:
        check_feasible(p.path)
    with pytest.raises(ValueError, match="feasible radius"):
        check_feasible(named_path("lv2").__class__(named_path("lv2").waypoints, 0.0))
    with pytest.raises(ValueError, match="survey"):
        named_path("nosuch")
    assert "neither a built-in path" in refused(["demo", "--path", "nosuch", "--out", "unused"])


# ----------------------------------------------------------------------------- the paired statistic
def _direct(b: np.ndarray, a: np.ndarray, ok: np.ndarray) -> tuple[float, float, float, int]:
    """The paired t-interval of mean(b − a) over ``ok``, written out (scipy's t quantile)."""
    d = (b - a)[ok]
    n = d.size
    half = st.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n)
    return d.mean(), d.mean() - half, d.mean() + half, n


def test_cell_ci_equals_a_direct_paired_t_interval_over_the_seeds_both_finished():
    """Synthetic per-seed numbers with failures in either arm and a non-finite value: each cell's
    mean difference, interval and n are the direct paired t-interval over the seeds valid in
    both; the verdicts follow Holm over the cells."""
    rng = np.random.default_rng(3)
    P, N = 3, 40
    a = rng.normal(2.0, 0.5, (P, N))
    b = a + np.array([[-0.3], [0.0], [0.4]]) + rng.normal(0, 0.2, (P, N))
    sa, sb = np.zeros((P, N), int), np.zeros((P, N), int)
    sa[0, :3] = 2
    sb[1, 5:9] = 3
    b[2, 7] = np.nan
    A = Batch({"m": a}, sa, np.zeros((P, N), int))
    B = Batch({"m": b}, sb, np.zeros((P, N), int))
    cells = cells_of(A, B, [{"x": float(i)} for i in range(P)], "m", 0.0, "negative")
    for p, c in enumerate(cells):
        ok = (sa[p] == 0) & (sb[p] == 0) & np.isfinite(a[p]) & np.isfinite(b[p])
        m, lo, hi, n = _direct(b[p], a[p], ok)
        assert c.n == n and c.dropped == N - n
        assert c.mean_diff == pytest.approx(m, rel=1e-12)
        assert c.ci95 == pytest.approx([lo, hi], rel=1e-12)
        assert c.mean_a == pytest.approx(a[p][ok].mean()) and c.mean_b == pytest.approx(b[p][ok].mean())
        assert (c.failed_a, c.failed_b) == (int(np.sum(sa[p] != 0)), int(np.sum(sb[p] != 0)))
    assert [c.n for c in cells] == [37, 36, 39]
    # the verdicts: one-sided t-tests against 0 (scipy), Holm over the three cells by hand
    oks = [(sa[p] == 0) & (sb[p] == 0) & np.isfinite(b[p]) for p in range(P)]
    less = [st.ttest_1samp((b[p] - a[p])[oks[p]], 0.0, alternative="less").pvalue for p in range(P)]
    more = [st.ttest_1samp((b[p] - a[p])[oks[p]], 0.0, alternative="greater").pvalue for p in range(P)]

    def holm(p):
        order = np.argsort(p)
        adj = np.maximum.accumulate([min(1.0, (len(p) - i) * p[j]) for i, j in enumerate(order)])
        return np.array([adj[list(order).index(i)] for i in range(len(p))])

    want = ["supported" if x < 0.05 else "contradicted" if y < 0.05 else "inconclusive"
            for x, y in zip(holm(less), holm(more))]
    assert [c.verdict for c in cells] == want
    assert want[0] == "supported" and want[2] == "contradicted"
    assert [c.p_claimed for c in cells] == pytest.approx(less, rel=1e-6)


# ----------------------------------------------------------------------------- the command
def test_compare_cli_writes_compare_json_with_cells_and_their_paired_intervals(tmp_path):
    """``compare`` on the benchmark, two rows over a 2 x 2 grid: compare.json holds one cell per
    point with the fields, configuration, command and versions; each cell's interval is the direct
    paired t-interval of the per-seed numbers in compare.npz; the figure is written."""
    out = tmp_path / "c"
    argv = ["compare", "--controllers", "cfdl,ffdl", "--sweep", "env.noise_std=0.05,0.2", "--sweep",
            "controller.lam=0.5,1.0", "--seeds", "12", "--steps", "60", "--out", str(out)]
    with contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0
    d = json.loads((out / "compare.json").read_text())
    assert d["study"] == "compare" and d["metric"] == "rmse" and d["config"]["seeds"] == 12
    assert "compare" in d["config"]["command"] and "jax" in d["config"]["versions"]
    assert (d["arm_a"]["name"], d["arm_a"]["controller"], d["arm_b"]["name"], d["arm_b"]["controller"]) == (
        "A", "cfdl", "B", "ffdl")
    assert [c["point"] for c in d["cells"]] == [{"env.noise_std": x, "controller.lam": y}
                                                for x in (0.05, 0.2) for y in (0.5, 1.0)]
    assert set(Cell._fields) <= set(d["cells"][0])
    with np.load(out / "compare.npz") as z:
        data = CompareArrays.from_arrays({k: z[k] for k in z.files})
    for p, c in enumerate(d["cells"]):
        ok = (data.A.status[p] == 0) & (data.B.status[p] == 0)
        m, lo, hi, n = _direct(data.B.metrics["rmse"][p].astype(float), data.A.metrics["rmse"][p].astype(float), ok)
        assert c["n"] == n and c["mean_diff"] == pytest.approx(m, rel=1e-9)
        assert c["ci95"] == pytest.approx([lo, hi], rel=1e-9)
        assert c["verdict"] in ("supported", "contradicted", "equivalent", "inconclusive")
    assert (out / "compare.png").stat().st_size > 0


def test_compare_one_row_under_two_settings(tmp_path):
    """One row, arm B under its own --arm-set: the setting is recorded on arm B only and changes
    its numbers; the seeds are the same (at the same setting the difference would be 0)."""
    out = tmp_path / "s"
    argv = ["compare", "--controllers", "ffdl", "--arm-set", "B:controller.lam=2.0", "--seeds", "10", "--steps", "60",
            "--no-plot", "--out", str(out)]
    with contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0
    d = json.loads((out / "compare.json").read_text())
    assert d["arm_a"]["settings"] == [] and d["arm_b"]["settings"] == ["controller.lam=2"]
    assert d["config"]["params"]["B"]["controller.lam"] == 2.0 != d["config"]["params"]["A"]["controller.lam"]
    assert len(d["cells"]) == 1 and d["cells"][0]["point"] == {} and d["cells"][0]["mean_diff"] != 0.0


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--controllers", "cfdl,ffdl,pfdl"], "--controllers"),
        (["--controllers", "ffdl"], "--arm-set"),
        (["--controllers", "ffdl", "--arm-set", "C:controller.lam=1"], "--arm-set"),
        (["--controllers", "ffdl", "--arm-set", "B:controller.nosuch=1"], "nosuch"),
        (["--controllers", "cfdl,ffdl", "--metric", "nosuch"], "--metric"),
        (["--controllers", "cfdl,ffdl", "--sweep", "controller.nosuch=1,2"], "nosuch"),
        (["--controllers", "cfdl,ffdl", "--delta", "-1"], "--delta"),
    ],
)
def test_compare_refuses_bad_options_by_name(extra, needle, tmp_path):
    out = tmp_path / "r"
    assert needle in refused(["compare", "--seeds", "4", "--steps", "20", "--out", str(out), *extra])
    assert not out.exists()
