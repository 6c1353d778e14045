"""Every learner of the table :data:`mfacjax.learning.LEARNERS` against the learner contract
(:class:`mfacjax.base.Learner`): it builds from its name, takes exactly the options its row lists
(anything else refused by name), follows the protocol, and — slow: a trial program compiles in
about a minute — runs 2 trials on the AUV autopilot with finite learning state. A new row of the
table is covered with no edit here."""

from __future__ import annotations

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import learning
from mfacjax.base import Learner
from mfacjax.learning import IESO_LEARNINGS, LEARNERS, LEARNINGS, LearnerEntry, learner

NAMES = tuple(LEARNERS)


@dataclasses.dataclass(frozen=True)
class _Loop:
    """Stands for an autopilot: what ``learner("ieso", loop)`` reads (its own ``learner``)."""

    def learner(self, *, lead=None, q_window=25):
        return learning.AutopilotLearner(lead=3 if lead is None else lead, q_window=q_window)


def test_the_table_is_the_one_list_of_names():
    assert LEARNINGS == NAMES and len(NAMES) >= 5
    assert IESO_LEARNINGS == tuple(n for n in NAMES if LEARNERS[n].needs_ieso)
    assert all(isinstance(e, LearnerEntry) and e.description for e in LEARNERS.values())


def test_learner_has_no_name_branch():
    """``learner`` reads the table: no comparison of ``name`` against a string literal."""
    import ast
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(learning.learner)))
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and any(isinstance(c, ast.Constant) and isinstance(c.value, str)
                                                 for c in ast.walk(node)):
            raise AssertionError(f"learner() compares against a string: {ast.unparse(node)}")


@pytest.mark.parametrize("name", NAMES)
def test_learner_builds_and_follows_the_protocol(name):
    lrn = learner(name, _Loop())
    assert isinstance(lrn, Learner), type(lrn)
    hash(lrn)  # a static argument of run_trials
    for m in ("init", "apply", "update", "save"):
        assert callable(getattr(lrn, m))


@pytest.mark.parametrize("name", NAMES)
def test_learner_options_are_the_listed_ones(name):
    entry = LEARNERS[name]
    with pytest.raises(ValueError, match=rf"learning '{name}' takes the options .*unknown option\(s\) \['bogus'\]"):
        learner(name, _Loop(), bogus=1)
    if dataclasses.is_dataclass(type(learner(name, _Loop()))) and name != "ieso":
        fields = {f.name for f in dataclasses.fields(type(learner(name, _Loop())))} - {"keep_current"}
        assert set(entry.options) == fields
    if entry.design_option is not None:  # the controller's design rule goes to that option
        assert getattr(learner(name, _Loop(), controller="pid"), entry.design_option) == learning.rule_design("pid")


def test_unknown_learning_refused_with_the_allowed_list():
    with pytest.raises(ValueError, match=r"learning must be one of \('none', 'ieso'"):
        learner("sgd", _Loop())
    for n in NAMES:
        if LEARNERS[n].takes_keep_current:
            assert learner(n, _Loop(), keep_current=False).keep_current is False
        else:
            with pytest.raises(ValueError, match="keep_current=True"):
                learner(n, _Loop(), keep_current=False)
    with pytest.raises(TypeError, match="keep_current must be a bool"):
        learner("none", _Loop(), keep_current="yes")
    with pytest.raises(ValueError, match="needs a loop with its own learner"):
        learner("ieso", object())


_AUTOPILOT: dict = {}


def _autopilot():
    if not _AUTOPILOT:
        from helpers import small_autopilot
        from mfacjax.guidance import LV2_WAYPOINTS
        from mfacjax.guidance.paths import Path

        loop = small_autopilot("ieso_ffdl")
        params = loop.params(Path(LV2_WAYPOINTS, turn_radius_m=50.0), dtype=jnp.float32)
        _AUTOPILOT.update(loop=loop, params=params, xs=loop.inputs(20, dtype=jnp.float32))
    return _AUTOPILOT["loop"], _AUTOPILOT["params"], _AUTOPILOT["xs"]


@pytest.mark.slow  # ~1 min per learner: one trial program each
@pytest.mark.parametrize("name", NAMES)
def test_learner_runs_two_trials_on_the_autopilot(name):
    from mfacjax.sim import METRICS_ONLY, run_trials, seed_keys

    loop, params, xs = _autopilot()
    lrn = learner(name, loop, controller="ieso_ffdl")
    tr = jax.device_get(run_trials(loop, params, seed_keys(0, 2), xs, 2, learner=lrn, save=METRICS_ONLY))
    status = np.asarray(tr.status)
    assert status.shape == (2, 2)
    # 20 steps do not complete the mission: NOT_COMPLETED is the only status a healthy run may have
    assert set(status.ravel().tolist()) <= {0, 8}, status
    for k in ("cross_track_rmse", "heading_rmse", "depth_rmse"):
        assert np.all(np.isfinite(np.asarray(tr.metrics[k]))), (k, tr.metrics[k])
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(tr.learned)
               if jnp.issubdtype(np.asarray(x).dtype, jnp.floating) and name != "none"), name
