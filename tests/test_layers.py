"""The package's layers import one way (docs/architecture.md), read from the source with ``ast``.

engine <- io <- render <- app; ``scenes/`` may use engine and render, never io internals' privates or
the app; ``analysis/`` imports nothing of taichi-dem; no module imports a private name (``_x``) of
another subpackage. Nothing is imported or run: a violation anywhere in the tree fails here.
"""
import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
LAYERS = ("engine", "io", "render", "app")          # bottom to top
ALLOWED = {                                          # what each part may import of ours
    "taichi_dem.engine": {"taichi_dem", "taichi_dem.engine"},
    "taichi_dem.io": {"taichi_dem", "taichi_dem.engine", "taichi_dem.io"},
    "taichi_dem.render": {"taichi_dem", "taichi_dem.engine", "taichi_dem.io", "taichi_dem.render", "analysis"},
    "taichi_dem.app": {"taichi_dem", "taichi_dem.engine", "taichi_dem.io", "taichi_dem.render", "taichi_dem.app",
                       "analysis"},
    "taichi_dem": {"taichi_dem", "taichi_dem.app"},  # __init__ / __main__
    "scenes": {"taichi_dem.engine", "taichi_dem.render", "scenes", "analysis"},
    "analysis": {"analysis"},
}
OURS = ("taichi_dem", "scenes", "analysis")


def _module_name(path: pathlib.Path, root: pathlib.Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _part(module: str) -> str:
    """The layer a module belongs to: taichi_dem.<layer>, scenes, analysis or taichi_dem itself. The
    folders scenes/ and analysis/ are installed as taichi_dem.scenes and taichi_dem.analysis: either
    name is the same part."""
    bits = module.split(".")
    if bits[0] == "taichi_dem" and len(bits) > 1 and bits[1] in LAYERS:
        return ".".join(bits[:2])
    if bits[0] == "taichi_dem" and len(bits) > 1 and bits[1] in ("scenes", "analysis"):
        return bits[1]
    return bits[0]


def imports(path: pathlib.Path, root: pathlib.Path = ROOT):
    """(imported module, names) of every import statement in the file, relative ones resolved."""
    me = _module_name(path, root)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")
                up = up[:len(up) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            yield base, [a.name for a in node.names]


def sources(root: pathlib.Path = ROOT):
    for top in OURS:
        yield from sorted((root / top).rglob("*.py"))


def violations(root: pathlib.Path = ROOT):
    out = []
    for path in sources(root):
        me = _part(_module_name(path, root))
        for mod, names in imports(path, root):
            if mod.split(".")[0] not in OURS:
                continue
            target = _part(mod)
            if target not in ALLOWED[me]:
                out.append(f"{path.relative_to(root)}: {me} imports {mod} (layer {target})")
            if target != me:
                out += [f"{path.relative_to(root)}: imports the private {mod}.{n} of another part"
                        for n in names if n.startswith("_") and not n.startswith("__")]
    return out


def test_imports_run_one_way():
    bad = violations()
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_violation(tmp_path):
    """Positive control on a small tree: an engine module importing the app and io, an app module importing
    scenes by name, a private name across layers; and a clean module that must pass."""
    files = {"taichi_dem/engine/probe.py": "from ..app.cli import main\nfrom taichi_dem.io.runfile import _json_default\n",
             "taichi_dem/app/probe.py": "import scenes\n",
             "taichi_dem/io/clean.py": "from ..engine.model import Model\nfrom ._own import _helper\n"}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    bad = violations(tmp_path)
    assert len(bad) == 4, bad       # engine -> app, engine -> io, the private name, app -> scenes
    assert any("taichi_dem.app imports scenes" in b for b in bad)
    assert any("engine imports taichi_dem.app.cli" in b for b in bad)
    assert any("private taichi_dem.io.runfile._json_default" in b for b in bad)


@pytest.mark.parametrize("path", [p for p in sources() if p.name == "__init__.py" and p.parent.name in LAYERS],
                         ids=lambda p: p.parent.name)
def test_each_layer_says_what_it_is_for(path):
    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc and len(doc.split()) >= 15, f"{path}: the package docstring should say what the layer is for"
    tree = ast.parse(path.read_text())
    exported = [n for n in ast.walk(tree) if isinstance(n, ast.Assign) and any(
        isinstance(t, ast.Name) and t.id == "__all__" for t in n.targets)]
    assert exported, f"{path}: no __all__ of public names"
