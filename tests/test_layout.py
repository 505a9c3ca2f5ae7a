"""The house rules of the package layout: one package per stage, each with a docstring saying what comes in and
what goes out; no step imports a later step, ``usd/`` or the CLI; ``usd/`` imports no step (type-only imports
under ``TYPE_CHECKING`` aside); no module much over 400 lines."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "usdanim"
# the pipeline's steps in order: a step may import only earlier ones (and the shared modules)
STEPS = ["scan", "reconstruction", "objects", "proxies", "sketch", "anim", "synth"]
SHARED = {"errors", "atomic", "progress", "types", "geometry", "open3d_lib", "__init__", "__main__"}
TOP = {"commands", "draw", "cli", "usd", "dataset", "clips_cli"}
MAX_LINES = 420


def _runtime_imports(path: Path) -> set[str]:
    """First-level usdanim module names ``path`` imports at run time (not under ``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text())
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    package = ["usdanim", *parts[:-1]]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[: len(package) - (child.level - 1)]
                    target = base + (child.module.split(".") if child.module else [])
                    if not child.module:  # from . import x: x a module, or a name of the package itself
                        for a in child.names:
                            sub = PACKAGE.joinpath(*target[1:], a.name)
                            module = sub.is_dir() or sub.with_suffix(".py").exists()
                            found.add((target + [a.name])[1] if module or len(target) > 1 else "__init__")
                        continue
                else:
                    target = (child.module or "").split(".")
                if target and target[0] == "usdanim" and len(target) > 1:
                    found.add(target[1])
            elif isinstance(child, ast.Import):
                for a in child.names:
                    t = a.name.split(".")
                    if t[0] == "usdanim" and len(t) > 1:
                        found.add(t[1])
            visit(child)

    visit(tree)
    return found


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_stage_is_a_package_with_a_docstring():
    for name in [
        "scan",
        "reconstruction",
        "objects",
        "proxies",
        "sketch",
        "anim",
        "usd",
        "synth",
        "commands",
        "draw",
        "dataset",
        "anim/mocap",
    ]:
        init = PACKAGE / name / "__init__.py"
        assert init.exists(), f"usdanim/{name}/ is not a package"
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc) > 60, f"usdanim/{name}/__init__.py says nothing of what comes in and goes out"


def test_steps_import_only_earlier_steps_and_usd_imports_no_step():
    problems = []
    for path in _modules():
        rel = path.relative_to(PACKAGE)
        here = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        for target in _runtime_imports(path) - {here} - SHARED:
            if here == "usd":
                problems.append(f"{rel} imports the step {target} (usd/ imports no step)")
            elif here in STEPS:
                if target in TOP:
                    problems.append(f"{rel} imports {target} (a step imports neither usd/, the commands nor the CLI)")
                elif target in STEPS and STEPS.index(target) > STEPS.index(here):
                    problems.append(f"{rel} imports the later step {target}")
    assert problems == []


def test_no_module_much_over_400_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in _modules() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_code_says_what_rules_do_not_their_tuning_history():
    """Tuning history ("seed 29: 9 cm past its arm", "0.693 -> 0.732") belongs in commit messages, not the code."""
    import re

    history = re.compile(r"\bseeds? \d+|\b0\.\d+ ?(->|→) ?0\.\d+|\bsynth (seed|scans?|chairs?|bookcases?|lamps?)\b")
    found = []
    for path in _modules():
        if path.relative_to(PACKAGE).parts[0] == "synth":
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if history.search(line):
                found.append(f"{path.relative_to(PACKAGE)}:{n}: {line.strip()}")
    assert found == []
