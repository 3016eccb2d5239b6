# SPDX-License-Identifier: MIT
"""Module boundaries of hcg_fe2, from the import statements of its source files (ast, no import).

Every ``import``/``from … import`` naming a module of the package is an edge of the intra-package
import graph, wherever it stands (module level or inside a function: a function-local import is
still a dependency). The tests assert:

* the graph has no cycle;
* ``hcg_fe2.ldpm`` (Numba kernels on plain arrays) imports nothing of the package outside ldpm
  except ``hcg_fe2.errors`` (``InputError`` for bad input), and never dolfinx, MPI or PETSc;
* the layer order (data flow) below: a module imports only its own sub-package and lower layers,
  never a higher layer or a peer of its own layer (``discrete`` and ``rve`` are peers);
* every module imports the package's own modules at the top of the file.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hcg_fe2"

#: The base modules: the package ``__init__`` (version), errors, logging, TOML configurations,
#: the MPI fail-fast guard, the deterministic mesh partitioner (DOLFINx imported inside its functions).
BASE = ("hcg_fe2", "hcg_fe2.errors", "hcg_fe2.log", "hcg_fe2.config", "hcg_fe2.parallel", "hcg_fe2.mesh_partition")

#: Layer of every part of the package; a module may import its own part and lower layers only.
LAYERS = {
    "base": 0,
    "hcg_fe2.ldpm": 1,                          # Numba kernels on plain arrays
    "hcg_fe2.geometry": 2,                      # mix, shapes, meshing, specimens, periodic RVEs
    "hcg_fe2.io": 3,                            # HDF5 specimens, VTU, run-folder files
    "hcg_fe2.discrete": 4, "hcg_fe2.rve": 4,    # peers: explicit discrete runs | periodic RVE
    "hcg_fe2.cg": 5,                            # coarse-graining calibration (uses the RVE)
    "hcg_fe2.fe2": 6,                           # FE² (RVE materials at the Gauss points)
    "hcg_fe2.cli": 7,
}

#: Third-party packages the kernels must never import.
FORBIDDEN_IN_LDPM = ("dolfinx", "mpi4py", "petsc4py", "ufl", "basix", "gmsh")

#: Parts whose modules must import the package's own modules at the top of the file.
TOP_LEVEL_ONLY = ("hcg_fe2.ldpm", "hcg_fe2.geometry", "hcg_fe2.io", "hcg_fe2.discrete", "hcg_fe2.rve", "hcg_fe2.cg",
                  "hcg_fe2.fe2", "hcg_fe2.cli")


def _modules() -> dict:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """[(imported name, line, at module level)] of every import statement of a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    top = {id(node) for node in tree.body}
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno, id(node) in top) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            out.append((module, node.lineno, id(node) in top))
            # ``from hcg_fe2.rve import mixed`` imports the module hcg_fe2.rve.mixed
            out += [(f"{module}.{alias.name}", node.lineno, id(node) in top) for alias in node.names
                    if f"{module}.{alias.name}" in MODULES]
    return out


def _graph() -> dict:
    """{module: {imported package module: first line}} (edges inside hcg_fe2 only)."""
    graph = {}
    for name, path in MODULES.items():
        edges = {}
        for target, line, _ in _imports(name, path):
            if target in MODULES and target != name:
                edges.setdefault(target, line)
        graph[name] = edges
    return graph


GRAPH = _graph()


def _part(module: str) -> str:
    """The entry of LAYERS a module belongs to (``base`` or the longest matching prefix)."""
    if module in BASE:
        return "base"
    best = None
    for key in LAYERS:
        if module == key or module.startswith(key + "."):
            if best is None or len(key) > len(best):
                best = key
    if best is None:
        raise AssertionError(f"module {module} has no layer in LAYERS: add it")
    return best


def _cycles(graph: dict) -> list:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, on_stack, stack, comps = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def test_graph_is_complete():
    """The walk finds the package (guards the tests below against an empty graph)."""
    assert len(MODULES) > 40
    assert "hcg_fe2.rve.solver" in GRAPH["hcg_fe2.fe2.rve_material"]
    assert "hcg_fe2.ldpm.kinematics" in GRAPH["hcg_fe2.rve.operators"]
    for name in MODULES:
        _part(name)                              # every module has a layer


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    detail = ["  " + " ↔ ".join(c) + ": " + ", ".join(f"{a} → {b} (line {GRAPH[a][b]})" for a in c
                                                     for b in c if b in GRAPH[a]) for c in cycles]
    assert not cycles, "import cycles:\n" + "\n".join(detail)


def test_ldpm_imports_only_ldpm_and_errors():
    bad = []
    for name, path in MODULES.items():
        if not (name == "hcg_fe2.ldpm" or name.startswith("hcg_fe2.ldpm.")):
            continue
        for target, line, _ in _imports(name, path):
            root = target.split(".")[0]
            if root in FORBIDDEN_IN_LDPM:
                bad.append(f"{name}:{line} imports {target}")
            elif root == "hcg_fe2" and not (target == "hcg_fe2.errors" or target.startswith("hcg_fe2.ldpm")):
                bad.append(f"{name}:{line} imports {target}")
    assert not bad, "hcg_fe2.ldpm must stay plain-array kernels:\n" + "\n".join(bad)


def test_layer_order():
    """geometry → ldpm kernels; discrete | rve → geometry, io; cg → rve; fe2 → cg, rve; no upward edge."""
    bad = []
    for name, edges in GRAPH.items():
        own = _part(name)
        for target, line in edges.items():
            other = _part(target)
            if other == own:
                continue
            if LAYERS[other] >= LAYERS[own]:
                bad.append(f"{name}:{line} → {target} (layer {own} = {LAYERS[own]} imports "
                           f"{other} = {LAYERS[other]})")
    assert not bad, "upward or sideways imports:\n" + "\n".join(bad)


@pytest.mark.parametrize("part", TOP_LEVEL_ONLY)
def test_package_imports_at_top_of_file(part):
    bad = []
    for name, path in MODULES.items():
        if not (name == part or name.startswith(part + ".")):
            continue
        for target, line, at_top in _imports(name, path):
            if not at_top and target.split(".")[0] == "hcg_fe2":
                bad.append(f"{name}:{line} imports {target} inside a function")
    assert not bad, "\n".join(bad)
