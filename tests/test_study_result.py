"""StudyResult (mfacjax.studies.result): typed records written as JSON with their definitions,
arrays by tree path, side files, scratch folders removed after saving, and the round trip
through StudyResult.load."""

from __future__ import annotations

import json
from typing import NamedTuple

import numpy as np
import pytest

from mfacjax.studies.result import Definition, StudyResult, as_json, definitions, flatten, unflatten


class Arm(NamedTuple):
    """Per-seed values of one arm: ``cost`` (N,), ``status`` (N,)."""

    cost: np.ndarray
    status: np.ndarray


class Rec(NamedTuple):
    """A toy record: ``name``, ``mean`` [m]."""

    name: str
    mean: float


DEFS = definitions(Rec, name=Definition("the arm's name"), mean=Definition("mean cost", "m"))


def test_definitions_need_every_field_and_no_other():
    with pytest.raises(ValueError, match=r"missing \['mean'\]"):
        definitions(Rec, name=Definition("x"))
    with pytest.raises(ValueError, match=r"unknown \['meen'\]"):
        definitions(Rec, name=Definition("x"), mean=Definition("y"), meen=Definition("z"))
    assert list(DEFS) == ["name", "mean"]


def test_arrays_by_tree_path_and_back():
    data = {"a": Arm(np.arange(3.0), np.zeros(3, int)), "b": Arm(np.ones(2), np.ones(2, int))}
    flat = flatten(data)
    assert set(flat) == {"a/cost", "a/status", "b/cost", "b/status"}
    back = unflatten(flat)
    np.testing.assert_array_equal(Arm(**back["a"]).cost, data["a"].cost)
    with pytest.raises(ValueError, match="must not contain '/'"):
        flatten({"a/b": np.zeros(1)})
    assert as_json(Rec("x", 1.5)) == {"name": "x", "mean": 1.5}


def test_save_writes_json_with_definitions_then_side_files_and_clears_scratch(tmp_path):
    scratch = tmp_path / "out" / ".chunks"
    scratch.mkdir(parents=True)
    written = []

    def side(path):
        written.append(path)
        path.write_text("{}")
        return path

    res = StudyResult.of("toy", Rec("x", 2.0), {"a": Arm(np.arange(2.0), np.zeros(2, int))}, definitions=DEFS,
                         files={"side.json": side, "plain.json": {"k": 1}}, scratch=(scratch,))
    paths = res.save(tmp_path / "out")
    assert set(paths) == {"npz", "json", "side", "plain"} and written == [tmp_path / "out" / "side.json"]
    d = json.loads(paths["json"].read_text())
    assert d == {"name": "x", "mean": 2.0, "definitions": {"name": {"meaning": "the arm's name", "units": ""},
                                                          "mean": {"meaning": "mean cost", "units": "m"}}}
    assert not scratch.exists()
    loaded = StudyResult.load(paths["json"])  # a study no loader is registered for: summary and arrays only
    assert loaded.record is None and loaded.summary == d and set(loaded.arrays) == {"a/cost", "a/status"}
    with pytest.raises(ValueError, match="exactly one study JSON"):
        StudyResult.load(tmp_path / "out")
