"""docs/own_plant.md runs: its ```python blocks are executed in order in one namespace, so the
guide cannot rot. The fast part (the plant, the protocol check, the 1 000-seed Monte Carlo of
FFDL and IESO-FFDL, the figures) is in the default run; the tuning section (tuning.tune and
tuning.train with 5 gains and 32 seeds per step, judged on held-out seeds) is ``slow``."""

from __future__ import annotations

import contextlib
import io
import re
import sys
import types
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "own_plant.md"
TUNING_SECTION = "## 6."


def blocks(text: str) -> list[tuple[str, str]]:
    """``(section heading, code)`` of every ```python block of ``text``, in order."""
    out, section = [], ""
    for m in re.finditer(r"^(## [^\n]*)$|^```python\n(.*?)^```", text, re.M | re.S):
        if m.group(1):
            section = m.group(1)
        else:
            out.append((section, m.group(2)))
    return out


def run_blocks(code_blocks: list[tuple[str, str]]) -> tuple[dict, list[str]]:
    """Execute the blocks in one module namespace (as a user's script would: dataclasses look
    their module up in ``sys.modules``); the stdout of each block."""
    module = types.ModuleType("own_plant_doc")
    sys.modules[module.__name__] = module
    ns = module.__dict__
    printed = []
    for i, (section, code) in enumerate(code_blocks):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            try:
                exec(compile(code, f"{DOC.name}, block {i} ({section})", "exec"), ns)  # noqa: S102 - the doc's own code
            except Exception as e:  # name the block that broke
                raise AssertionError(
                    f"docs/own_plant.md block {i} under {section!r} raised {type(e).__name__}: {e}"
                ) from e
        printed.append(buf.getvalue())
    return ns, printed


def _close_figures() -> None:
    import matplotlib.pyplot as plt

    plt.close("all")


def test_block_extraction_sees_every_section():
    bl = blocks(DOC.read_text(encoding="utf-8"))
    sections = {s.split()[1] for s, _ in bl}
    assert {"1.", "2.", "3.", "4.", "5.", "6."} <= sections
    assert blocks("## A\n```python\nx = 1\n```\n```text\nnot code\n```\n") == [("## A", "x = 1\n")]


def test_own_plant_guide_runs_the_monte_carlo_and_figures():
    bl = [b for b in blocks(DOC.read_text(encoding="utf-8")) if not b[0].startswith(TUNING_SECTION)]
    ns, printed = run_blocks(bl)
    try:
        results = ns["results"]
        assert set(results) == {"FFDL", "IESO-FFDL"}
        for name, r in results.items():
            assert r.status.shape == (1000,), name
            text = repr(r)
            assert len(text) <= 5000 and "1000 seeds × 300 steps" in text and "Wilson 95 %" in text, text
        mc = next(p for p in printed if "IESO-FFDL" in p and "Result:" in p)
        assert len(mc) <= 5000, len(mc)  # what the Monte Carlo block prints: both results
        assert "surfaced" not in mc  # no AUV status for a tank
        assert "controller.pg.mu" in "".join(printed) and "plant.outflow" in "".join(printed)  # gain paths listed
        ref = [ln for ln in ns["fig_y"].axes[0].get_lines() if ln.get_label() == "reference"]
        assert len(ref) == 1 and ref[0].get_linestyle() == "--"
        assert ns["fig_zoom"].axes[0].get_xlim() == (90.0, 140.0)
    finally:
        _close_figures()


@pytest.mark.slow
def test_own_plant_guide_tunes_to_a_lower_held_out_cost():
    ns, printed = run_blocks(blocks(DOC.read_text(encoding="utf-8")))
    try:
        assert ns["cost_tune"] < ns["cost_initial"], (ns["cost_tune"], ns["cost_initial"])
        assert ns["cost_train"] < ns["cost_initial"], (ns["cost_train"], ns["cost_initial"])
        assert ns["trained"].steps_done == 15 and len(ns["gains"]) == 5
        assert all(len(p) <= 5000 for p in printed)
    finally:
        _close_figures()
