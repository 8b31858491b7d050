"""The package is laid out as its architecture (issue 22): imports run one way, cli -> render ->
integrator -> materials -> scene -> core, with io called only by the loader, the render set-up,
the CLI and the benchmark; no import cycle among the modules' top-level imports; one module
each imports embreex, trimesh and OpenEXR; and docs/design.md's module table is the package."""
from __future__ import annotations

import ast
import pathlib
import re
from collections import defaultdict

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "pathtracer"
# the layers, lowest first: a module may import its own layer and the layers below it
LAYERS = ("core", "scene", "materials", "integrator", "render", "top")
# io reads and writes files: it may use the data layers, and only these call it
IO_MAY_IMPORT = {"core", "scene", "materials", "io"}
IO_CALLERS = {"pathtracer.io", "pathtracer.render.setup", "pathtracer.render.result", "pathtracer.cli", "pathtracer.bench",
              "pathtracer"}
ONLY_IMPORTER = {"embreex": "pathtracer.integrator.accel", "trimesh": "pathtracer.io.gltf.geometry",
                 "OpenEXR": "pathtracer.io.exr"}


def _modules() -> dict:
    """module name -> path, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: pathlib.Path):
    """(imported module, top_level) of every import in a module, relative imports resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top = set(map(id, tree.body))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, id(node) in top
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            submodules = [f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in _MODULES]
            if len(submodules) < len(node.names):  # names defined in the module itself
                yield module, id(node) in top
            for sub in submodules:  # `from pathtracer.x import y` where y is a module: that module
                yield sub, id(node) in top


_MODULES = _modules()


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "pathtracer":
        return "outside"
    if len(parts) == 1 or parts[1] in ("cli", "bench"):
        return "top"
    return parts[1]


def _is_io_caller(module: str) -> bool:
    return any(module == c or module.startswith(c + ".") for c in IO_CALLERS if c != "pathtracer") or module == "pathtracer"


def test_imports_run_one_way():
    wrong = []
    for name, path in _MODULES.items():
        here = _layer(name)
        for module, _ in _imports(name, path):
            there = _layer(module)
            if there == "outside" or module == name:
                continue
            if module == "pathtracer" and here != "top":
                # the package's version, read lazily (cluster.versions): the one upward reference
                if "from pathtracer import __version__" not in path.read_text():
                    wrong.append(f"{name} imports the top-level package")
                continue
            if there == "io":
                if not _is_io_caller(name):
                    wrong.append(f"{name} ({here}) imports {module}: io is called only by {sorted(IO_CALLERS)}")
                continue
            if here == "io":
                if there not in IO_MAY_IMPORT:
                    wrong.append(f"{name} (io) imports {module} ({there})")
                continue
            if LAYERS.index(there) > LAYERS.index(here):
                wrong.append(f"{name} ({here}) imports {module} ({there}), a layer above it")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles():
    """Among the modules' top-level imports (lazy imports inside functions excepted: a cycle there
    would still be a design smell, but it cannot break an import)."""
    graph = defaultdict(set)
    for name, path in _MODULES.items():
        for module, top in _imports(name, path):
            if top and module in _MODULES and module != name:
                graph[name].add(module)
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for name in sorted(_MODULES):
        if name not in state:
            visit(name, [name])
    assert not cycles, "\n".join(cycles)


def test_one_module_imports_each_heavy_dependency():
    importers = defaultdict(set)
    for name, path in _MODULES.items():
        for module, _ in _imports(name, path):
            root = module.split(".")[0]
            if root in ONLY_IMPORTER:
                importers[root].add(name)
    assert {k: sorted(v) for k, v in importers.items()} == {k: [v] for k, v in ONLY_IMPORTER.items()}


def test_the_module_table_in_docs_design_is_the_package():
    """docs/design.md lists every module of the package, once, as a table row | `path` | ... |."""
    text = (ROOT / "docs" / "design.md").read_text()
    listed = re.findall(r"^\| `(pathtracer/[\w/]+\.py)` \|", text, flags=re.M)
    actual = sorted(str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py"))
    assert len(listed) == len(set(listed)), "a module is listed twice"
    assert sorted(listed) == actual, (f"missing from docs/design.md: {sorted(set(actual) - set(listed))}; "
                                      f"listed but absent: {sorted(set(listed) - set(actual))}")


def test_the_layer_rule_catches_an_upward_import(tmp_path):
    """The rule above can fail: a scene module importing the integrator is reported."""
    here, there = _layer("pathtracer.scene.scene"), _layer("pathtracer.integrator.path")
    assert LAYERS.index(there) > LAYERS.index(here)
    assert not _is_io_caller("pathtracer.integrator.path") and _is_io_caller("pathtracer.render.setup")
