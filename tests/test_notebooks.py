"""Every notebook in ``notebooks/`` runs top to bottom in a real Jupyter kernel.

Each ``notebooks/*.ipynb`` is executed with nbclient in an ipykernel (the kernel is this test
process's interpreter, ``sys.executable``, through a kernelspec written to a temporary
``JUPYTER_PATH``: no kernel registered by the user or the system is ever used). The working
directory of the kernel is ``notebooks/``. Timeout: 600 s per cell. The test asserts:

* every cell (code and markdown) carries an ``id`` in the file as stored (nbformat ≥ 4.5);
* no code cell produced an ``error`` output (all errors are reported, with their cell);
* every **figure cell** produced at least one ``image/png`` output.

Figure-cell rule: a code cell is a figure cell if its metadata tags contain ``"figure"``, *or* its
source calls a plotting function (regex :data:`FIGURE_SOURCE`: ``plot_…(``, ``plt.``,
``.plot(``, ``.savefig(`` or ``Figure(``). The tag is the contract notebook authors are asked to
follow; the source rule is a safety net so that a figure cell whose tag was forgotten is still
checked. A cell that matches the source rule but must not draw (rare) can opt out with the tag
``"no-figure"``.

The harness itself is tested against notebooks built on the fly that must fail (a raising cell,
a figure cell with no image, a cell without an id), so a broken check cannot pass silently.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="install the notebooks extra: pip install -e '.[notebooks]'")
nbclient = pytest.importorskip("nbclient", reason="install the notebooks extra: pip install -e '.[notebooks]'")
pytest.importorskip("ipykernel", reason="install the notebooks extra: pip install -e '.[notebooks]'")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
#: Notebooks longer than the default run allows (~60 s): executed by their own ``slow`` test.
SLOW_NOTEBOOKS = ("auv_lv2.ipynb", "explore_lv2.ipynb")
#: Notebooks executed once by their own test, which also reads their outputs.
OWN_TEST_NOTEBOOKS = ("explore.ipynb",)
NOTEBOOKS = sorted(p for p in NOTEBOOK_DIR.glob("*.ipynb") if p.name not in SLOW_NOTEBOOKS + OWN_TEST_NOTEBOOKS)
CELL_TIMEOUT_S = 600
KERNEL_NAME = "mfacjax-test-python3"

#: Source patterns that make an untagged code cell a figure cell (see the module docstring).
FIGURE_SOURCE = re.compile(r"\bplot_\w+\s*\(|\bplt\.|\.plot\s*\(|\.savefig\s*\(|\bFigure\s*\(")


@pytest.fixture(scope="module")
def kernel_name(tmp_path_factory):
    """A kernelspec that runs ``sys.executable`` (the venv's interpreter), found first."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "mfacjax tests (sys.executable)",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    mp = pytest.MonkeyPatch()
    mp.setenv("JUPYTER_PATH", str(root))
    # A backend forced from the environment (MPLBACKEND=Agg in CI) would suppress inline figures;
    # the kernel picks its own inline backend, as in a user's Jupyter.
    mp.delenv("MPLBACKEND", raising=False)
    yield KERNEL_NAME
    mp.undo()


def _tags(cell) -> set[str]:
    return set(cell.get("metadata", {}).get("tags", []))


def is_figure_cell(cell) -> bool:
    """The figure-cell rule of the module docstring."""
    if cell.get("cell_type") != "code":
        return False
    tags = _tags(cell)
    if "no-figure" in tags:
        return False
    source = cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])
    return "figure" in tags or bool(FIGURE_SOURCE.search(source))


def cells_without_id(path: Path) -> list[int]:
    """Indices of cells with no ``id`` in the stored file (read raw: nbformat would add them)."""
    raw = json.loads(path.read_text(encoding="utf-8"))
    return [i for i, c in enumerate(raw["cells"]) if not c.get("id")]


def run_notebook(path: Path, kernel: str, cwd: Path | None = None) -> list[str]:
    """Execute ``path`` in a fresh kernel; return the list of problems (empty: all good)."""
    return execute_notebook(path, kernel, cwd)[0]


def execute_notebook(path: Path, kernel: str, cwd: Path | None = None):
    """``(problems, executed notebook)`` of :func:`run_notebook` (the outputs, for a test that
    reads them)."""
    problems = [f"cell {i} has no id" for i in cells_without_id(path)]
    nb = nbformat.read(str(path), as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name=kernel,
        allow_errors=True,  # run to the end and report every error, not only the first
        resources={"metadata": {"path": str(cwd or path.parent)}},
    )
    client.execute()
    n_code = 0
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        n_code += 1
        outputs = cell.get("outputs", [])
        for out in outputs:
            if out.get("output_type") == "error":
                tb = "\n".join(out.get("traceback", [])[-3:])
                tb = re.sub(r"\x1b\[[0-9;]*m", "", tb)  # strip ANSI colours
                problems.append(f"cell {i} raised {out.get('ename')}: {out.get('evalue')}\n{tb}")
        if is_figure_cell(cell):
            has_png = any("image/png" in out.get("data", {}) for out in outputs)
            if not has_png:
                kinds = [sorted(out.get("data", {})) or out.get("output_type") for out in outputs]
                problems.append(f"figure cell {i} produced no image/png output (outputs: {kinds})")
    if n_code == 0:
        problems.append("the notebook has no code cell")
    return problems, nb


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no notebook"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_in_a_kernel(path, kernel_name):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert any(is_figure_cell(c) for c in nb["cells"]), f"{path.name}: no figure cell (tag one 'figure')"
    problems = run_notebook(path, kernel_name)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)


def test_notebooks_are_stored_without_outputs():
    """Notebooks are stored clean (no outputs, no execution counts): the tests produce the outputs."""
    for path in sorted(NOTEBOOK_DIR.glob("*.ipynb")):
        raw = json.loads(path.read_text(encoding="utf-8"))
        dirty = [i for i, c in enumerate(raw["cells"])
                 if c["cell_type"] == "code" and (c.get("outputs") or c.get("execution_count") is not None)]
        assert not dirty, f"{path.name}: code cells {dirty} are stored with outputs or execution counts"


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")


def test_explore_notebook_builds_the_bench_sets_a_value_and_prints_the_round_trip(kernel_name):
    """notebooks/explore.ipynb (issue 31): the ship's step test → first gains → a 1000-seed bench; a
    value set programmatically re-runs the compiled simulation (1 compilation, the output moved),
    the widget is displayed, the round trip is printed (read here, never asserted against a
    clock); the benchmark bench likewise; a figure returned by ``Result.plot`` at the end of a
    cell is shown once."""
    path = NOTEBOOK_DIR / "explore.ipynb"
    problems, nb = execute_notebook(path, kernel_name)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)
    code = [c for c in nb.cells if c.cell_type == "code"]
    printed = "\n".join(_text(c) for c in code)
    for line in printed.splitlines():
        if "round trip" in line:
            print(line)  # the measured round trips (pytest -s shows them)
    assert re.search(r"ship, 1000 seeds: round trip \d+\.\d+ s .*compilations 1", printed)
    assert re.search(r"benchmark, 1000 seeds: round trip \d+\.\d+ s .*compilations 1", printed)
    assert "mean ISE" in printed and "--set controller.lam=" in printed
    view = "application/vnd.jupyter.widget-view+json"
    widgets = [c for c in code if any(view in o.get("data", {}) for o in c.get("outputs", []))]
    assert len(widgets) == 2  # the ship's and the benchmark's panels
    overlay = next(c for c in code if "r_default.plot(" in "".join(c.source))
    assert sum("image/png" in o.get("data", {}) for o in overlay.outputs) == 1  # shown once, not twice
    table = next(c for c in code if "compare(r_design" in "".join(c.source))
    html = "".join(o.get("data", {}).get("text/html", "") for o in table.outputs)
    assert "<table>" in html and "design − default" in html and "overshoot" in html


@pytest.mark.slow
def test_explore_lv2_notebook_runs_in_a_kernel(kernel_name):
    """The bench on the Lv.2 mission (16 seeds; ~100 s of compilation): runs, shows the panel and the
    figure, prints the round trip with 1 compilation."""
    path = NOTEBOOK_DIR / "explore_lv2.ipynb"
    problems, nb = execute_notebook(path, kernel_name)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)
    printed = "\n".join(_text(c) for c in nb.cells if c.cell_type == "code")
    print(next(line for line in printed.splitlines() if "round trip" in line))
    assert re.search(r"Lv\.2, 16 seeds: round trip \d+\.\d+ s .*compilations 1", printed)


@pytest.mark.slow
def test_auv_lv2_notebook_runs_in_a_kernel(kernel_name):
    """The Lv.2 study step by step (vehicle, ocean, one run, Monte Carlo, figure 6; ~100 s, nearly
    all compilation): every cell runs, every figure cell shows a PNG, the notebook's checks hold."""
    path = NOTEBOOK_DIR / "auv_lv2.ipynb"
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert any(is_figure_cell(c) for c in nb["cells"]), f"{path.name}: no figure cell"
    problems = run_notebook(path, kernel_name)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)


# ------------------------------------------------------------------ the harness can fail


def _write_nb(path: Path, cells, ids: bool = True) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = cells
    nbformat.write(nb, str(path))
    if not ids:
        raw = json.loads(path.read_text())
        for c in raw["cells"]:
            c.pop("id", None)
        raw["nbformat_minor"] = 4
        path.write_text(json.dumps(raw))
    return path


def test_harness_catches_errors_missing_images_and_ids(tmp_path, kernel_name):
    new = nbformat.v4.new_code_cell
    good_fig = new(
        "import matplotlib.pyplot as plt\nfig, ax = plt.subplots()\nax.plot([0, 1], [1, 0]);",
        metadata={"tags": ["figure"]},
    )
    no_image = new("x = 1  # claims to draw, draws nothing", metadata={"tags": ["figure"]})
    untagged_no_image = new("import matplotlib.pyplot as plt\nplt.close('all')")
    raises = new("raise RuntimeError('boom in a cell')")
    ok = _write_nb(tmp_path / "ok.ipynb", [good_fig])
    bad = _write_nb(tmp_path / "bad.ipynb", [good_fig, no_image, untagged_no_image, raises])
    noid = _write_nb(tmp_path / "noid.ipynb", [new("1 + 1")], ids=False)

    assert run_notebook(ok, kernel_name) == []
    problems = run_notebook(bad, kernel_name)
    text = "\n".join(problems)
    assert "figure cell 1 produced no image/png" in text
    assert "figure cell 2 produced no image/png" in text  # found by the source rule, not the tag
    assert "cell 3 raised RuntimeError: boom in a cell" in text
    assert "figure cell 0" not in text and len(problems) == 3
    assert run_notebook(noid, kernel_name) == ["cell 0 has no id"]


def test_montecarlo_notebook_draws_the_robustness_map():
    """notebooks/montecarlo.ipynb (run by test_notebook_runs_in_a_kernel) draws the map of the
    benchmark sweep and replays a worst seed: the contract of issue 10, item 7."""
    nb = json.loads((NOTEBOOK_DIR / "montecarlo.ipynb").read_text(encoding="utf-8"))
    figures = ["".join(c["source"]) for c in nb["cells"] if is_figure_cell(c)]
    assert any("map_figure(" in s for s in figures) and any("replay(" in s for s in figures)


def test_tuning_notebook_tunes_then_draws_the_landscape():
    """notebooks/tuning.ipynb (run by test_notebook_runs_in_a_kernel) tunes the benchmark, then
    evaluates a (λ, ρ) grid in one vmapped call and draws it: the contract of issue 11, item 8."""
    nb = json.loads((NOTEBOOK_DIR / "tuning.ipynb").read_text(encoding="utf-8"))
    code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    assert "tuning.train(" in code and "jax.vmap(one)" in code
    assert any("contourf(" in "".join(c["source"]) for c in nb["cells"] if is_figure_cell(c))
