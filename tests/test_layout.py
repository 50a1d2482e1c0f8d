"""The package's layout: module sizes, no import cycles, layers that import only downwards,
and a repository that cites no document outside itself."""

from __future__ import annotations

import ast
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "avatar_steps"
MAX_MODULE_LINES = 450
MAX_CLI_LINES = 250
# Documents outside the repository that a file must not cite (spelled in pieces, so that this
# file does not cite them either).
OUTSIDE = ("CONVENTIONS" + ".md", "../" + "shared")
# The command-line layer: the only modules that may import the commands and the run folder.
COMMAND_LAYER = ("avatar_steps.cli", "avatar_steps.__main__", "avatar_steps.steps")


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_imports(path: Path, modules) -> set:
    """The avatar_steps modules a module imports (anywhere in it, functions included).

    ``from avatar_steps.hull import grid`` imports the submodule ``avatar_steps.hull.grid``;
    ``from avatar_steps.hull import Grid`` imports the package ``avatar_steps.hull``."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("avatar_steps"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("avatar_steps"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in modules else node.module)
    return out


@pytest.fixture(scope="module")
def graph():
    modules = {module_name(p): p for p in PKG.rglob("*.py")}
    return {m: {i for i in package_imports(p, modules) if i in modules and i != m} for m, p in modules.items()}


def test_module_sizes():
    sizes = {module_name(p): len(p.read_text().splitlines()) for p in PKG.rglob("*.py")}
    assert len(sizes) > 30
    too_long = {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not too_long, f"modules over {MAX_MODULE_LINES} lines: {too_long}"
    assert sizes["avatar_steps.cli"] <= MAX_CLI_LINES


def test_no_import_cycles(graph):
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n) :] + [n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, f"import cycles: {cycles[:3]}"
    # The walk saw the layers' real edges (a graph with no edges would pass trivially).
    assert "avatar_steps.pipeline" in graph["avatar_steps.steps.reconstruct"]


def test_layers(graph):
    def in_layer(m, layer):
        return any(m == x or m.startswith(x + ".") for x in layer)

    for m, deps in graph.items():
        if in_layer(m, COMMAND_LAYER):
            continue
        assert not any(in_layer(d, COMMAND_LAYER) for d in deps), f"{m} imports the command line: {deps}"
        if m != "avatar_steps.runfolder":
            assert "avatar_steps.runfolder" not in deps, f"{m} imports the run-folder layer"
    assert "avatar_steps.runfolder" in graph["avatar_steps.steps.hull"]


def test_no_document_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    assert len(files) > 50
    bad = []
    for f in files:
        p = REPO / f
        if (
            p.suffix not in (".py", ".md", ".smk", ".yaml", ".yml", ".rst", ".txt", ".toml", ".sh", "")
            or not p.is_file()
        ):
            continue
        text = p.read_text(errors="replace")
        if any(name in text for name in OUTSIDE):
            bad.append(f)
    assert not bad, f"files citing a document outside the repository: {bad}"
    assert (REPO / "docs" / "conventions.md").is_file()


def test_readme_length():
    n = len((REPO / "README.md").read_text().splitlines())
    assert 50 < n <= 250, f"README.md has {n} lines"
