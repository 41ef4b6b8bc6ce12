"""The package's layout: imports flow one way, old module paths still import.

The import graph is read from the source with ``ast`` (every import, at module level and inside
functions, relative or absolute), so a cycle or a hidden in-function import fails here, not only
in a reviewer's tool.
"""

from __future__ import annotations

import ast
import graphlib
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import smplmocap
from smplmocap import _moved

PKG = Path(smplmocap.__file__).resolve().parent


def _module_name(path: Path, root: Path = PKG) -> tuple[str, str]:
    """('smplmocap.a.b', its package) of a source file under the package folder ``root``."""
    parts = ["smplmocap", *path.relative_to(root).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
        return ".".join(parts), ".".join(parts)
    return ".".join(parts), ".".join(parts[:-1])


def _modules() -> dict[str, Path]:
    return {
        _module_name(p)[0]: p
        for p in PKG.rglob("*.py")
        if "__pycache__" not in p.parts and "blender" not in p.parts  # blender/: runs in Blender
    }


def _imports(path: Path, modules: dict[str, Path], root: Path = PKG) -> list[tuple[str, int, bool]]:
    """(imported smplmocap module, line, inside a function) for each import in ``path``."""
    me, pkg = _module_name(path, root)
    tree = ast.parse(path.read_text(encoding="utf-8"))
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside.update(id(n) for n in ast.walk(node) if n is not node)
    out = []
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names if a.name.split(".")[0] == "smplmocap"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "smplmocap":
                continue
            # `from pkg import name`: the submodule when `name` is one, else the module itself
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod for a in node.names]
        for t in targets:
            if t != me:
                out.append((t, node.lineno, id(node) in inside))
    return out


def test_the_import_graph_has_no_cycle_and_no_import_inside_a_function():
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    hidden = []
    for m, path in modules.items():
        for target, line, in_function in _imports(path, modules):
            graph[m].add(target)
            if in_function:
                hidden.append(f"{path.relative_to(PKG)}:{line}: {target}")
    assert not hidden, "imports inside functions (import at module level; optional extras go " \
        "through smplmocap._optional):\n" + "\n".join(hidden)

    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        raise AssertionError(f"an import cycle: {' -> '.join(exc.args[1])}") from None


#: the layers of docs/ARCHITECTURE.md ("The layout"), bottom first: a module imports only from
#: its own layer and those below
LAYERS: list[tuple[str, ...]] = [
    ("errors", "limits", "_numbers", "_optional", "_io", "_npz", "_frames", "_version", "_moved",
     "samples"),
    ("geometry",),
    ("body",),
    ("smpl_model",),
    ("_synthetic",),  # a made-up SMPLModel for tests and benchmarks
    ("capture",),
    ("asf_amc", "formats"),
    ("retargeting",),
    ("imitator",),
    ("fidelity_report",),
    ("pipeline",),
    ("export",),
    ("view",),
    ("batch",),
    ("commands",),
    ("cli",),
    ("viewer", "__main__"),
    ("",),  # the package top
]


def _layer(module: str) -> int:
    head = module.split(".")[1] if "." in module else ""
    for i, names in enumerate(LAYERS):
        if head in names:
            return i
    raise AssertionError(f"{module} is in no layer of LAYERS (add it, and to docs/ARCHITECTURE.md)")


def test_imports_run_down_the_layers():
    modules = _modules()
    up = []
    for m, path in modules.items():
        for target, line, _ in _imports(path, modules):
            if _layer(target) > _layer(m):
                up.append(f"{path.relative_to(PKG)}:{line}: {m} imports {target}, a layer above it")
    assert not up, "\n".join(up)


def test_the_cycle_check_sees_a_cycle(tmp_path):
    """The check above can fail: two modules importing each other (one inside a function)."""
    a = tmp_path / "a.py"
    a.write_text("from .b import x\n")
    b = tmp_path / "b.py"
    b.write_text("def f():\n    from .a import y\n")
    fake = {"smplmocap.a": a, "smplmocap.b": b}
    assert _imports(a, fake, tmp_path) == [("smplmocap.b", 1, False)]
    assert _imports(b, fake, tmp_path) == [("smplmocap.a", 2, True)]
    with pytest.raises(graphlib.CycleError):
        graphlib.TopologicalSorter({"smplmocap.a": {"smplmocap.b"}, "smplmocap.b": {"smplmocap.a"}}).prepare()


def test_the_design_cards_modules_stay_at_the_top():
    for name in ("asf_amc", "smpl_model", "imitator", "viewer"):
        assert (PKG / f"{name}.py").is_file(), name


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_an_old_module_path_imports_the_moved_module_with_a_warning(old):
    new = importlib.import_module(f"smplmocap.{_moved.MOVED[old]}")
    sys.modules.pop(f"smplmocap.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"smplmocap.{old} moved to smplmocap.{_moved.MOVED[old]}"):
        mod = importlib.import_module(f"smplmocap.{old}")
    assert mod is new  # one module object: patching the old name patches the real one
    assert mod.__spec__.name == new.__name__  # its own spec, not the alias's
    assert not (PKG / f"{old}.py").exists()


def test_the_package_never_imports_an_old_path():
    """Every module imports under -W error::DeprecationWarning (so none uses a moved path)."""
    names = sorted(m for m in _modules() if m != "smplmocap.__main__")
    code = (
        "import importlib, warnings\n"
        "warnings.filterwarnings('error', category=DeprecationWarning, module='smplmocap')\n"
        "warnings.filterwarnings('error', message='smplmocap.')\n"
        f"for m in {names!r}:\n"
        "    importlib.import_module(m)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr[-2000:]


def test_the_public_export_functions_stay_functions_after_their_modules_load():
    """``smplmocap.export_bvh`` is the function even once ``smplmocap.export`` and its writer
    modules are imported (a submodule of the same name used to replace it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import smplmocap.export
        import smplmocap.export.bvh

        for old in _moved.MOVED:
            importlib.import_module(f"smplmocap.{old}")
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("smplmocap.export_bvh")  # the function's name: no module there

    for name in ("export_glb", "export_bvh", "export_mesh_sequence", "render_frames", "fidelity",
                 "load", "retarget", "show", "to_html"):
        assert callable(getattr(smplmocap, name)), name
        assert not isinstance(getattr(smplmocap, name), type(smplmocap)), name
