"""E-A (claim C3): arms as values checked against the scenario (the row table, a user's row), the arm syntax
(κ option, redrawn current, the refusal of combinations that do
not exist), the grid and the run sets, the guard counts, the baseline pairing, the figure from
plain arrays; E-A itself at test size in the slow set."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfacjax.studies import claims as CL
from mfacjax.studies.claims import learning as L


@pytest.fixture(scope="module")
def sc():
    from mfacjax.studies.claims.experiment import feasible_scenario

    return feasible_scenario()


def test_an_arm_parses_its_kappa_and_its_current():
    a = L.LearningArm.parse("ieso_ffdl@k1/ilc+redrawn")
    assert (a.controller, a.kappa, a.learning, a.keep_current, a.spec) == (
        "ieso_ffdl",
        1.0,
        "ilc",
        False,
        "ieso_ffdl@k1",
    )
    assert a == L.LearningArm("ieso_ffdl", "ilc", 1.0, redrawn=True) and str(a) == "ieso_ffdl@k1/ilc+redrawn"
    b = L.LearningArm.parse("pid/none")
    assert (b.controller, b.kappa, b.learning, b.keep_current, b.spec) == ("pid", None, "none", True, "pid")
    assert L.LearningArm.parse("ieso_ffdl@k0.5/ieso").kappa == 0.5
    assert CL.Sizes(learning_arms=("ieso_ffdl/ieso", b)).learning_arms == (L.LearningArm("ieso_ffdl", "ieso"), b)


@pytest.mark.parametrize("arm, match", [
    ("ieso_ffdl@k2/ilc", "ieso_ffdl@k2/ilc.*kappa must be a number in \\[0, 1\\]"),
    ("ieso_ffdl@kx/ilc", "ieso_ffdl@kx/ilc.*kappa"),
    ("ieso_ffdl@1/ilc", "controller\\[@k<kappa>\\]/learning"),
    ("ieso_ffdl/ilc+again", "controller\\[@k<kappa>\\]/learning"),
    ("pid/forget", "pid/forget.*learning must be one of"),
])
def test_a_malformed_arm_is_refused_by_name(arm, match):
    with pytest.raises(ValueError, match=match):
        L.LearningArm.parse(arm)
    with pytest.raises(ValueError, match=match):  # before anything runs
        CL.Sizes(learning_arms=("ieso_ffdl/ieso", arm))


@pytest.mark.parametrize("arm, match", [
    ("pid/ieso", "pid/ieso.*does not exist.*no observer"),
    ("ffdl/ieso_iter", "ffdl/ieso_iter.*does not exist"),
    ("eso_ffdl/ieso", "eso_ffdl/ieso.*not the IESO"),
    ("pid@k1/ilc", "pid@k1/ilc.*kappa.*no observer"),
    ("nobody/ilc", "nobody/ilc.*controller must be one of the rows of scenario 'lv2'"),
])
def test_an_arm_that_does_not_exist_on_the_scenario_is_refused_by_name(sc, arm, match):
    a = L.LearningArm.parse(arm)  # well-formed: the scenario decides
    with pytest.raises(ValueError, match=match):
        a.check(sc)
    with pytest.raises(ValueError, match=match):  # before anything runs
        CL.run_claims(CL.Sizes(learning_arms=("ieso_ffdl/ieso", arm)), parts=("learning",), tune=False)


def test_a_row_registered_in_the_scenario_can_be_an_arm(sc):
    """The check reads the scenario's own controller table: a row added to it (here a copy of the
    IESO row under a user's name) is an arm like a shipped one."""
    import dataclasses

    row = dataclasses.replace(sc.controller("ieso_ffdl"), name="my_ieso")
    mine = sc.replace(controllers=(*sc.controllers, row))
    arm = L.LearningArm("my_ieso", "ieso")
    assert arm.check(mine) is arm
    with pytest.raises(ValueError, match="my_ieso"):
        arm.check(sc)


def test_the_grid_and_the_run_sets(sc):
    arms, absent = L.grid(sc)
    assert set(absent) == {
        "pid/ieso",
        "pid/ieso_iter",
        "ffdl/ieso",
        "ffdl/ieso_iter",
    }  # the IESO's learnings need the IESO
    assert all("no observer" in why for why in absent.values())
    grid = CL.LEARNING_GRID
    assert set(arms) <= set(grid) and len(set(grid)) == len(grid)
    assert {str(a) for a in grid if a.redrawn} == {
        "ieso_ffdl/none+redrawn",
        "ieso_ffdl/ieso+redrawn",
        "ieso_ffdl/ilc+redrawn",
    }
    for sizes in (CL.FULL, CL.QUICK):
        assert str(sizes.learning_arms[0]) == "ieso_ffdl/ieso"  # the claim's arm: IESO-FFDL with its own learning
        assert set(sizes.learning_arms) <= set(grid)
        for arm in sizes.learning_arms:  # every learning arm has its controller's no-learning arm beside it
            assert arm.learning == "none" or L.baseline_of(arm, sizes.learning_arms) is not None, arm


def test_the_baseline_is_the_same_controller_without_learning():
    names = ("ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl@k1/ieso", "ieso_ffdl@k1/none", "ieso_ffdl/ilc+redrawn",
             "ieso_ffdl/ieso+redrawn", "ieso_ffdl/none+redrawn", "pid/ilc")
    run = tuple(L.LearningArm.parse(n) for n in names)
    base = {str(a): (None if (b := L.baseline_of(a, run)) is None else str(b)) for a in run}
    assert base == {
        "ieso_ffdl/ieso": "ieso_ffdl/none",
        "ieso_ffdl/none": None,
        "ieso_ffdl@k1/ieso": "ieso_ffdl@k1/none",
        "ieso_ffdl@k1/none": None,
        "ieso_ffdl/ilc+redrawn": "ieso_ffdl/none+redrawn",
        "ieso_ffdl/ieso+redrawn": "ieso_ffdl/none+redrawn",
        "ieso_ffdl/none+redrawn": None,
        "pid/ilc": None,
    }
    # a redrawn arm without a redrawn baseline falls back on the kept one
    assert L.baseline_of(L.LearningArm.parse("ieso_ffdl/ilc+redrawn"), (L.LearningArm.parse("ieso_ffdl/none"),)) == \
        L.LearningArm.parse("ieso_ffdl/none")


def test_guard_counts_read_every_watch_of_the_learner_state():
    from mfacjax.learning.base import DIVERGED, LEARNING, REFUSED, watch_init

    def watch(status):
        w = watch_init(3, np.float32)
        return w._replace(status=np.asarray(status, np.int32))

    from mfacjax.learning.ilc import ILCLearned
    from mfacjax.learning.mfailc import MFAILCLearned

    z = np.zeros(4)
    state = ILCLearned(
        z, z, None, None, watch([LEARNING, DIVERGED, LEARNING, REFUSED]), watch([DIVERGED, DIVERGED, LEARNING, REFUSED])
    )
    assert L.guard_counts(state) == {
        "heading": L.GuardCount(stopped=1, refused=1),
        "pitch": L.GuardCount(stopped=2, refused=1),
    }
    one = MFAILCLearned(z, z, z, z, z, None, watch([REFUSED, LEARNING, LEARNING, LEARNING]))
    assert L.guard_counts(one) == {"heading": L.GuardCount(stopped=0, refused=1)}
    assert L.guard_counts((np.zeros(4), np.zeros((4, 3)))) is None  # no guard in the learner


def test_trials_to_90():
    assert L.trials_to_90(np.array([2.0, 1.0, 0.5, 0.2, 0.21])) == 4
    assert L.trials_to_90(np.array([1.0, 1.1, 1.2])) is None


def test_the_figure_groups_the_arms_by_controller():
    from mfacjax.studies.claims import figures as F

    rng = np.random.default_rng(0)
    names = ["ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl@k1/ilc", "ieso_ffdl@k1/none", "pid/ilc+redrawn", "pid/none"]
    arr = {n: L.TrialRun(2.0 + rng.normal(0, 0.1, (8, 4)), np.ones(8, bool)) for n in names}
    labels = {n: f"{n.partition('/')[0].split('@')[0].upper()}, {n.partition('/')[2]}" for n in names}
    groups = {"IESO-FFDL": names[:2], "IESO-FFDL, κ = 1": names[2:4], "PID": names[4:]}
    versus = {
        "ieso_ffdl/ieso": "ieso_ffdl/none",
        "ieso_ffdl@k1/ilc": "ieso_ffdl@k1/none",
        "pid/ilc+redrawn": "pid/none",
    }
    fig = F.learning(arr, labels, metric="cross-track RMSE [m]", unit="m", groups=groups, versus=versus)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 5  # three controllers, the effect against no learning, the claim's paired panel
    assert "κ = 1" in visible[1].get_title()
    assert [t.get_text() for t in visible[3].get_yticklabels()] == list(versus)


@pytest.mark.slow  # three arms compiled on 2 seeds × 2 trials of the whole mission (~1-2 min)
def test_ea_at_test_size_writes_every_arm_record():
    from mfacjax.studies.claims.experiment import feasible_scenario
    from mfacjax.studies.claims.records import to_json

    arms = ("ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl@k1/ilc+redrawn")
    sizes = CL.Sizes(held_out=2, trials=2, learning_arms=arms)
    (o,) = L.run(CL.Context(CL.SeedSets(0, sizes), tune=False, lv2_factory=feasible_scenario))
    r = to_json(o.record())
    assert r["id"] == "C3"
    by = r["arms"]["by_arm"]
    for a in arms:
        rec = by[a]
        assert set(L.ArmRecord._fields) == set(rec), a
        assert len(rec["per_trial_mean"]) == len(rec["failed_per_trial"]) == 2
        assert o.arrays[a].per_trial.shape == (2, 2)
    assert by["ieso_ffdl@k1/ilc+redrawn"]["kappa"] == 1.0 and by["ieso_ffdl@k1/ilc+redrawn"]["guard"] is not None
    assert by["ieso_ffdl/ieso"]["vs_none_trial_J"]["baseline"] == "ieso_ffdl/none"
    assert by["ieso_ffdl/none"]["vs_none_trial_J"] is None
    assert by["ieso_ffdl@k1/ilc+redrawn"]["vs_none_trial_J"] is None  # no none arm of IESO-FFDL with kappa = 1 here
    assert "pid/ieso" in r["arms"]["combinations_that_do_not_exist"]
    per = o.arrays["ieso_ffdl/ieso"].per_trial
    assert r["effect"] == pytest.approx(float(np.mean(per[:, -1] - per[:, 0]))) or math.isnan(r["effect"])
