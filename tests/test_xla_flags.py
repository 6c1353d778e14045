"""XLA flag sets (mfacjax/_xla_flags.py): every set's results against float64 references.

Each set runs in its own process (XLA reads its flags once): the calm Lv.2 mission and the
benchmark trajectory in float32 against float64, the Lv.2 mission in its ocean against the default
set's float32 seed by seed (``benchmarks/flag_sets.py``). The refused ``512`` set runs too: the
test shows whether its fault is present on the CPU at hand (it passes on AVX2 CPUs, where the
512-bit preference has no 512-bit target). On AVX2 the default run checks ``default`` and
``hoisted`` (:data:`FAST_SETS`: the 512-bit sets are their bit-equal twins there), ``make test-slow``
every set.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys

import pytest

from mfacjax import _host, _xla_flags

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import flag_sets as FS  # noqa: E402


#: The sets the default run checks. On a CPU with AVX-512 every set (the 512-bit preference changes
#: the code there, and the sets are what this test is for). On a CPU without it the two 512-bit sets
#: are their 256-bit twins, bit for bit (measured on AVX2: ``hoisted+512`` = ``hoisted`` and ``512`` =
#: ``default`` in every metric of both missions and the benchmark trajectory), so the default run
#: checks the reference and the set ``auto`` picks, and ``make test-slow`` the twins too: each set is a
#: process compiling two Lv.2 missions.
FAST_SETS = FS.SETS if _xla_flags.auto_choice() == "hoisted+512" else ("default", "hoisted")


def _selected_sets(session) -> tuple[str, ...]:
    """The sets whose test was collected and not deselected (``-m 'not slow'`` leaves FAST_SETS);
    every set when the twins' test runs (it compares them all)."""
    selected = {getattr(item, "originalname", item.name) for item in session.items}
    if "test_the_default_run_leaves_out_only_bit_equal_twins" in selected:
        return FS.SETS
    names = {
        item.callspec.params["name"]
        for item in session.items
        if getattr(item, "originalname", "") == "test_flag_set_matches_references"
    }
    return tuple(s for s in FS.SETS if s in names or s in FAST_SETS)


@pytest.fixture(scope="module")
def flag_set_results(request):
    a = argparse.Namespace(sets=_selected_sets(request.session), lv2_seeds=2, lv2_steps=4200, bench_steps=700,
                           rounds=0, time_seeds=0, time_steps=0)
    procs = {s: FS.start(s, a, f64=(s == "default")) for s in a.sets}
    import json

    res = {}
    for s, p in procs.items():
        line = p.stdout.readline()
        p.stdin.close()
        assert p.wait() == 0 and line, f"the {s} worker failed"
        res[s] = json.loads(line)
    return res


@pytest.mark.parametrize("name", [s if s in FAST_SETS else pytest.param(s, marks=pytest.mark.slow) for s in FS.SETS])
def test_flag_set_matches_references(flag_set_results, name):
    res = flag_set_results[name]
    expect = _xla_flags.compose("", _xla_flags.FLAG_SETS[name])
    assert res["flags"]["set"] == name and res["flags"]["xla_flags"] == expect
    v = FS.verdict(res, flag_set_results["default"])
    assert v["ok"], {
        k: v[k] for k in ("checks", "calm_max_rel_vs_f64", "ocean_max_rel_vs_default_f32", "bench_max_abs_vs_f64")
    }


def test_verdict_rejects_a_changed_result(flag_set_results):
    """The check can fail: a 1e-3 relative change of one calm metric, of one ocean seed's metric,
    or 1e-5 on one benchmark sample (what a miscompile far smaller than the 2x of the 512-bit
    fault would do) each fails the verdict."""
    ref, good = flag_set_results["default"], flag_set_results[_xla_flags.auto_choice()]
    assert FS.verdict(good, ref)["ok"]
    for part, key in (("calm_f32", "cross_track_rmse"), ("ocean_f32", "depth_rmse")):
        bad = copy.deepcopy(good)
        bad[part]["metrics"][key][0] *= 1.001
        assert not FS.verdict(bad, ref)["ok"], part
    bad = copy.deepcopy(good)
    bad["bench_f32"][300] += 1e-5
    assert not FS.verdict(bad, ref)["checks"]["bench_trajectory"]


@pytest.mark.slow  # needs the results of every set (the default run computes FAST_SETS only)
def test_the_default_run_leaves_out_only_bit_equal_twins(flag_set_results):
    """Why :data:`FAST_SETS` may leave sets out: on a CPU without AVX-512 each 512-bit set gives its
    256-bit twin's results bit for bit; with AVX-512 nothing is left out."""
    if _xla_flags.auto_choice() == "hoisted+512":
        assert FAST_SETS == FS.SETS
        return
    for a, b in (("hoisted", "hoisted+512"), ("default", "512")):
        for part in ("ocean_f32", "calm_f32", "bench_f32"):
            assert flag_set_results[a][part] == flag_set_results[b][part], (a, b, part)


def test_this_process_runs_the_auto_set():
    """The suite itself runs under the set ``auto`` picks (conftest imports JAX but starts no
    backend before ``import mfacjax``) unless the environment chose another."""
    rec = _xla_flags.record()
    if os.environ.get(_xla_flags.ENV, "auto") == "auto" and not rec["user_xla_flags"]:
        assert rec["set"] == _xla_flags.auto_choice()
    assert rec["simd"] == _host.simd()


def test_auto_choice_follows_the_isa(monkeypatch):
    monkeypatch.setattr(_host, "simd", lambda: "avx512f")
    assert _xla_flags.auto_choice() == "hoisted+512"
    monkeypatch.setattr(_host, "simd", lambda: "avx2")
    assert _xla_flags.auto_choice() == "hoisted"


def test_compose_keeps_the_users_flags():
    fs = _xla_flags.FLAG_SETS["hoisted+512"]
    assert _xla_flags.compose("", fs) == (
        f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={_xla_flags.HOIST_THRESHOLD}"
        " --xla_cpu_experimental_ynn_fusion_type= --xla_cpu_prefer_vector_width=512"
    )
    # a user's own value of a flag wins; other extra options are merged into the one option
    user = "--xla_cpu_prefer_vector_width=256 --xla_backend_extra_options=foo=1"
    out = _xla_flags.compose(user, fs)
    assert "--xla_cpu_prefer_vector_width=256" in out and "=512" not in out
    assert (
        f"--xla_backend_extra_options=foo=1,xla_cpu_small_while_loop_byte_threshold={_xla_flags.HOIST_THRESHOLD}" in out
    )
    mine = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=7"
    assert (
        _xla_flags.compose(mine, _xla_flags.FLAG_SETS["hoisted"]) == mine + " --xla_cpu_experimental_ynn_fusion_type="
    )
    assert _xla_flags.compose("--foo", _xla_flags.FLAG_SETS["default"]) == "--foo"


def test_resolve_refuses_unknown_and_unsafe_sets(monkeypatch):
    monkeypatch.delenv(_xla_flags.ENV_UNSAFE, raising=False)
    with pytest.raises(ValueError, match="MFACJAX_XLA_FLAGS must be one of auto, off, default"):
        _xla_flags.resolve("fast")
    with pytest.raises(ValueError, match="refused: it changes results"):
        _xla_flags.resolve("512")
    monkeypatch.setenv(_xla_flags.ENV_UNSAFE, "1")
    assert _xla_flags.resolve("512").name == "512"
    assert _xla_flags.resolve("off").name == "default"
