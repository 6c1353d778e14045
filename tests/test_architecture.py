"""Import and naming rules of the architecture (checked on the source, so a violation fails here):

* the drivers (``mfacjax.sim``) import no block, loop, tuning or study module;
* blocks (controllers, estimators, observers, plants, environment, ocean) import no driver, loop,
  tuning or study module;
* ``mfacjax.scenarios`` imports blocks, loops, drivers and low modules only (no study, figure,
  CLI, tuning or robustness module);
* no block, loop or driver module imports a scenario, study, figure or CLI module;
* the package has no import cycle (module-level and function-level imports alike);
* every import goes down (or along) the floors of :data:`FLOORS` — low modules, blocks, drivers,
  loops, learning, scenarios, tuning, figures, robustness, studies, CLI — but for the declared
  exceptions of :data:`ALLOWED_UPWARD`;
* outside ``mfacjax/scenarios/`` at most :data:`MAX_SCENARIO_NAME_COMPARISONS` comparisons against a
  scenario-name literal remain; ``loops/`` and ``sim/`` compare against no controller-name literal.

Every rule is a function of a source tree, and each is shown to fail on a planted violation.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mfacjax"
BLOCKS = ("controllers", "estimators", "observers", "plants", "environment", "ocean")
DRIVER_FORBIDDEN = BLOCKS + ("loops", "tuning", "studies", "cli", "maneuvers")
BLOCK_FORBIDDEN = ("sim", "loops", "tuning", "studies", "cli", "maneuvers")
#: what a scenario module may not import: it is plain data over blocks, loops and drivers
SCENARIO_FORBIDDEN = ("studies", "figures", "plotting", "cli", "tuning", "robustness", "maneuvers")
#: what no block, loop or driver module may import
LOWER_FORBIDDEN = ("scenarios", "studies", "figures", "plotting", "cli")
LOWER = BLOCKS + ("guidance", "loops", "sim")
#: scenario names that code outside mfacjax/scenarios/ must not test for (with scenarios.names())
SCENARIO_NAMES = frozenset({"lv2", "benchmark", "scenario1", "scenario2", "observer", "mimo"})
CONTROLLER_NAMES = frozenset({"pid", "cfdl", "ffdl", "pfdl", "ieso_ffdl", "eso_ffdl"})
MAX_SCENARIO_NAME_COMPARISONS = 3
#: the one declared exception to the layer rule: ``Result.plot`` (results draw themselves, the
#: python-control convention) imports the figures lazily, inside the method, when a user asks
#: for a figure; nothing in the figures imports ``sim.result``, so no cycle follows
ALLOWED_UPWARD = {("sim/result.py", "figures")}
#: the floors of the package, lowest first: a module imports only from its own floor or below
#: (``mfacjax/__init__.py`` and ``__main__`` stand above them all). A new top-level module or
#: package must be placed here (the test names it otherwise).
FLOORS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("low", ("_validate", "_io", "_host", "_timing", "_version", "_xla_flags", "angles", "base", "constraints", "tree",
             "trig", "rng", "stats", "smooth", "geometry", "references", "metrics")),
    ("blocks", BLOCKS + ("guidance", "protocol")),
    ("drivers", ("sim",)),
    ("loops", ("loops",)),
    ("learning", ("learning",)),
    ("scenarios", ("scenarios",)),
    ("tuning", ("tuning", "design")),
    ("figures", ("figures", "plotting")),
    ("robustness", ("robustness",)),
    ("studies", ("studies", "explore")),
    ("cli", ("cli",)),
)


def _modules(sub: str, root: Path | None = None) -> list[Path]:
    p = (PKG if root is None else root) / sub
    return sorted(p.rglob("*.py")) if p.is_dir() else ([p.with_suffix(".py")] if p.with_suffix(".py").exists() else [])


def _imports(path: Path) -> set[str]:
    """Top-level ``mfacjax.<x>`` names imported anywhere in the module (also inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + (
                [f"{node.module}.{a.name}" for a in node.names] if node.module == "mfacjax" else []
            )
        else:
            continue
        for n in names:
            parts = n.split(".")
            if parts[0] == "mfacjax" and len(parts) > 1:
                out.add(parts[1])
    return out


# --------------------------------------------------------------------------- the module import graph


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: Path = PKG) -> dict[str, dict[str, int]]:
    """``{module: {imported module: line}}`` over every module of the package at ``root``.

    Every ``import``/``from … import`` counts, at module level or inside a function. ``from X
    import n`` is an edge to ``X.n`` when that is a module, else to ``X``; relative imports are
    resolved. Importing a submodule also runs its parents' ``__init__``, but those implicit edges
    are left out (every package that re-exports a submodule would otherwise be a cycle).
    """
    files = {_module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    pkg = root.name

    def known(name: str) -> str | None:
        parts = name.split(".")
        while parts and ".".join(parts) not in files:
            parts.pop()
        return ".".join(parts) or None

    graph: dict[str, dict[str, int]] = {}
    for mod, path in files.items():
        edges: dict[str, int] = {}
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
                    here = here[: len(here) - (node.level - 1)]
                    base = ".".join(here + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for t in targets:
                if t.split(".")[0] != pkg:
                    continue
                dep = known(t)
                if dep is not None and dep != mod:
                    edges.setdefault(dep, node.lineno)
        graph[mod] = edges
    return graph


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Cycles of ``graph`` found by a depth-first search: one per back edge, each a list of modules
    that starts and ends with the same module (rotations deduplicated)."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []
    cycles: list[list[str]] = []
    seen: set[tuple[str, ...]] = set()

    def visit(u: str) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, {})):
            if state.get(v) == 1:
                cyc = stack[stack.index(v):]
                i = cyc.index(min(cyc))
                key = tuple(cyc[i:] + cyc[:i])
                if key not in seen:
                    seen.add(key)
                    cycles.append(list(key) + [key[0]])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


def _describe_cycle(cycle: list[str], graph: dict[str, dict[str, int]], root: Path) -> str:
    files = {_module_name(p, root): p for p in root.rglob("*.py")}
    hops = [f"{a} -> {b} ({files[a].relative_to(root.parent)}:{graph[a][b]})" for a, b in zip(cycle, cycle[1:])]
    return " -> ".join(cycle) + "\n    " + "\n    ".join(hops)


# --------------------------------------------------------------------------- name literals


def _str_constants(node: ast.AST) -> Iterable[str]:
    """The string constants a comparison operand stands for: itself, or the elements of a literal
    tuple/list/set (``x in ("a", "b")``)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node.value
    elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        for e in node.elts:
            if isinstance(e, ast.Constant) and isinstance(e.value, str):
                yield e.value


def literal_comparisons(paths: Iterable[Path], names: frozenset[str], base: Path) -> list[str]:
    """``"file:line: source"`` of every ``Compare`` node with an operand that is one of ``names``
    (or a literal tuple/list/set holding one)."""
    out = []
    for path in paths:
        src = path.read_text()
        for node in sorted(
            (n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.Compare)), key=lambda n: (n.lineno, n.col_offset)
        ):
            hit = sorted({s for operand in [node.left, *node.comparators] for s in _str_constants(operand)} & names)
            if hit:
                out.append(
                    f"{path.relative_to(base)}:{node.lineno}: {ast.get_source_segment(src, node)}  [{', '.join(hit)}]"
                )
    return out


def _scenario_names() -> frozenset[str]:
    from mfacjax import scenarios

    return SCENARIO_NAMES | frozenset(scenarios.names())


def _outside_scenarios(root: Path) -> list[Path]:
    return [p for p in sorted(root.rglob("*.py")) if "scenarios" not in p.relative_to(root).parts[:1]]


# --------------------------------------------------------------------------- the rules on the package


@pytest.mark.parametrize("path", _modules("sim"), ids=lambda p: p.name)
def test_drivers_import_no_block_loop_tuning_or_study(path):
    bad = _imports(path) & set(DRIVER_FORBIDDEN)
    assert not bad, f"{path.relative_to(PKG.parent)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", [p for b in BLOCKS for p in _modules(b)], ids=lambda p: str(p.relative_to(PKG)))
def test_blocks_import_no_driver_loop_tuning_or_study(path):
    bad = _imports(path) & set(BLOCK_FORBIDDEN)
    assert not bad, f"{path.relative_to(PKG.parent)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _modules("scenarios"), ids=lambda p: p.name)
def test_scenarios_import_blocks_loops_and_drivers_only(path):
    bad = _imports(path) & set(SCENARIO_FORBIDDEN)
    assert not bad, f"{path.relative_to(PKG.parent)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", [p for s in LOWER for p in _modules(s)], ids=lambda p: str(p.relative_to(PKG)))
def test_blocks_loops_and_drivers_import_no_scenario_study_figure_or_cli(path):
    rel = str(path.relative_to(PKG))
    bad = {m for m in _imports(path) & set(LOWER_FORBIDDEN) if (rel, m) not in ALLOWED_UPWARD}
    assert not bad, f"{path.relative_to(PKG.parent)} imports {sorted(bad)}"


def test_the_package_has_no_import_cycle():
    graph = import_graph(PKG)
    assert len(graph) > 50 and "mfacjax.cli" in graph  # the graph covers the package
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe_cycle(c, graph, PKG) for c in cycles)


def upward_imports(graph: dict[str, dict[str, int]], floors=FLOORS) -> tuple[list[str], list[str]]:
    """``(upward edges "a -> b (file:line)", top-level names that no floor holds)`` of ``graph``."""
    floor = {m: i for i, (_, names) in enumerate(floors) for m in names}
    up, unplaced = [], set()
    for a, deps in graph.items():
        ta = a.split(".")[1] if a.count(".") else None
        if ta in (None, "__main__"):
            continue
        for b, line in deps.items():
            tb = b.split(".")[1] if b.count(".") else None
            if tb is None or tb == ta:
                continue
            for t in (ta, tb):
                if t not in floor:
                    unplaced.add(t)
            if ta in floor and tb in floor and floor[tb] > floor[ta]:
                up.append(f"{a} -> {b} ({a.replace('.', '/')}.py:{line})")
    return sorted(up), sorted(unplaced)


def test_imports_go_down_the_floors():
    up, unplaced = upward_imports(import_graph(PKG))
    assert not unplaced, f"top-level modules on no floor (add them to FLOORS): {unplaced}"
    allowed = {f"mfacjax.{a.removesuffix('.py').replace('/', '.')}" for a, _ in ALLOWED_UPWARD}
    bad = [e for e in up if e.split(" -> ")[0] not in allowed]
    assert not bad, "imports up the floors:\n" + "\n".join(bad)
    assert len(up) <= 1, f"at most one declared back-arrow, found {len(up)}: {up}"


def test_floor_rule_sees_an_upward_import(tmp_path):
    pkg = _plant(
        tmp_path / "mfacjax",
        {
            "__init__.py": "",
            "tree.py": "def f():\n    from mfacjax.tuning import paths\n",
            "tuning/__init__.py": "",
            "tuning/paths.py": "from mfacjax import tree\n",
            "newthing.py": "from mfacjax import tree\n",
        },
    )
    up, unplaced = upward_imports(import_graph(pkg))
    assert up == ["mfacjax.tree -> mfacjax.tuning.paths (mfacjax/tree.py:2)"] and unplaced == ["newthing"]


def test_few_comparisons_against_a_scenario_name_outside_the_scenarios():
    hits = literal_comparisons(_outside_scenarios(PKG), _scenario_names(), PKG.parent)
    assert len(hits) <= MAX_SCENARIO_NAME_COMPARISONS, (
        f"{len(hits)} comparisons against a scenario-name literal outside mfacjax/scenarios/ "
        f"(at most {MAX_SCENARIO_NAME_COMPARISONS}):\n" + "\n".join(hits))


def test_loops_and_drivers_compare_against_no_controller_name():
    hits = literal_comparisons(_modules("loops") + _modules("sim"), CONTROLLER_NAMES, PKG.parent)
    assert not hits, "controller-name literals in loops/ or sim/:\n" + "\n".join(hits)


# --------------------------------------------------------------------------- each rule sees a planted violation


def test_rule_checker_sees_a_violation(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("def f():\n    from mfacjax.loops import siso\n")
    assert "loops" in _imports(f)


def _plant(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_scenario_and_lower_import_rules_see_a_violation(tmp_path):
    pkg = _plant(tmp_path / "mfacjax", {
        "__init__.py": "",
        "scenarios/__init__.py": "",
        "scenarios/mine.py": "from mfacjax.loops import siso\n\ndef f():\n    from mfacjax.studies import tune\n",
        "loops/__init__.py": "",
        "loops/x.py": "def g():\n    import mfacjax.figures.common\n",
        "sim/y.py": "from mfacjax import scenarios\n",
    })
    assert _imports(_modules("scenarios", pkg)[-1]) & set(SCENARIO_FORBIDDEN) == {"studies"}
    lower = {p.name: _imports(p) & set(LOWER_FORBIDDEN) for s in LOWER for p in _modules(s, pkg)}
    assert lower == {"__init__.py": set(), "x.py": {"figures"}, "y.py": {"scenarios"}}


def test_cycle_finder_sees_a_function_level_cycle(tmp_path):
    pkg = _plant(tmp_path / "mfacjax", {
        "__init__.py": "from mfacjax import a\n",
        "a.py": "from mfacjax.sub import b\n",
        "sub/__init__.py": "",
        "sub/b.py": "from . import c\n",
        "sub/c.py": "def late():\n    from ..a import thing\n",
        "d.py": "import mfacjax.a\n",  # into the cycle, not part of it
    })
    graph = import_graph(pkg)
    assert graph["mfacjax.sub.b"] == {"mfacjax.sub.c": 1}
    assert graph["mfacjax.sub.c"] == {"mfacjax.a": 2}
    cycles = import_cycles(graph)
    assert cycles == [["mfacjax.a", "mfacjax.sub.b", "mfacjax.sub.c", "mfacjax.a"]]
    text = _describe_cycle(cycles[0], graph, pkg)
    assert "mfacjax/sub/c.py:2" in text
    # and without the late import there is none
    (pkg / "sub" / "c.py").write_text("def late():\n    return 1\n")
    assert import_cycles(import_graph(pkg)) == []


def test_literal_scanner_sees_comparisons(tmp_path):
    f = tmp_path / "m.py"
    f.write_text(
        "def f(sc, c, name):\n"
        "    if sc.name == 'lv2':\n"
        "        pass\n"
        "    if name in ('benchmark', 'other'):\n"
        "        pass\n"
        "    if 'pid' != c:\n"
        "        pass\n"
        "    choices = ['lv2', 'mimo']  # not a comparison\n"
        "    return sc.study not in ['observer']\n")
    hits = literal_comparisons([f], SCENARIO_NAMES, tmp_path)
    assert [h.split(":")[1] for h in hits] == ["2", "4", "9"]
    assert "sc.name == 'lv2'" in hits[0]
    assert [h.split(":")[1] for h in literal_comparisons([f], CONTROLLER_NAMES, tmp_path)] == ["6"]


# --------------------------------------------------------------------------- string keys in the study layer


def string_keys(path: Path) -> tuple[int, int]:
    """``(string keys, lines)`` of a module: string constants used as dict-literal keys, as
    subscripts (``d["x"]``, ``d[f"{a}_x"]``), as the first argument of ``.get``/``.pop``/
    ``.setdefault``/``.option``, and on the left of ``in`` — the marks of a record kept as a dict
    of string keys rather than a typed one."""
    tree = ast.parse(path.read_text())
    n = 0
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            n += sum(isinstance(k, ast.Constant) and isinstance(k.value, str) for k in node.keys)
        elif isinstance(node, ast.Subscript):
            sl = node.slice
            n += (isinstance(sl, ast.Constant) and isinstance(sl.value, str)) or isinstance(sl, ast.JoinedStr)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.args and \
                node.func.attr in {"get", "pop", "setdefault", "option"}:
            a = node.args[0]
            n += isinstance(a, ast.JoinedStr) or (isinstance(a, ast.Constant) and isinstance(a.value, str))
        elif isinstance(node, ast.Compare) and any(isinstance(o, (ast.In, ast.NotIn)) for o in node.ops):
            n += isinstance(node.left, ast.Constant) and isinstance(node.left.value, str)
    return n, len(path.read_text().splitlines())


def string_keys_per_100_lines(paths: Iterable[Path]) -> float:
    k = lines = 0
    for p in paths:
        a, b = string_keys(p)
        k, lines = k + a, lines + b
    return 100.0 * k / max(lines, 1)


def test_string_key_counter_sees_dict_records(tmp_path):
    f = tmp_path / "m.py"
    f.write_text('def f(r, d):\n    x = {"a": 1, "b": 2}\n    y = r["a"] + r.get("b", 0) + d[f"{r}_x"]\n'
                 '    return "a" in r, x, y, r.name\n')
    assert string_keys(f) == (6, 4)


#: string keys per 100 lines, at most (a ratchet: measured at 10.3 / 0.7 / 6.0 when the study layer moved to
#: typed records, from 31.7 / 30.1 / 10.5; the studies at 7.40 once the benchmark and observer NPZ took tree paths
#: and the study configs and the gains file became records — the issue's target of 8 met)
STRING_KEYS_AT_MOST = {"studies": 7.5, "studies/claims": 1.0, "figures": 6.5}


@pytest.mark.parametrize("sub", sorted(STRING_KEYS_AT_MOST))
def test_the_study_layer_speaks_typed_records(sub):
    paths = [p for p in (PKG / sub).rglob("*.py") if sub != "studies" or "claims" not in p.relative_to(PKG).parts]
    got = string_keys_per_100_lines(paths)
    limit = STRING_KEYS_AT_MOST[sub]
    assert got <= limit, f"mfacjax/{sub}: {got:.1f} string keys per 100 lines (at most {limit})"
