"""docs/hooks.md documents every hook of metazoo/hookspecs.py (with its signature), and no other."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEADING = re.compile(r"^## `(\w+)\((.*)\)`\s*$", re.MULTILINE)


def hookspecs() -> dict[str, str]:
    """Hook name -> its parameters, read from the source (the decorated functions)."""
    tree = ast.parse((ROOT / "metazoo" / "hookspecs.py").read_text())
    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and any(
            isinstance(d, ast.Name) and d.id == "hookspec" for d in node.decorator_list
        ):
            params = [a.arg for a in node.args.posonlyargs + node.args.args + node.args.kwonlyargs]
            out[node.name] = ", ".join(params)
    return out


def documented() -> dict[str, str]:
    return dict(HEADING.findall((ROOT / "docs" / "hooks.md").read_text()))


def test_hookspecs_are_found():
    assert {"register_methods", "register_task_samplers", "register_agents"} <= set(hookspecs())


def test_every_hook_is_documented_with_its_signature():
    docs = documented()
    missing = sorted(set(hookspecs()) - set(docs))
    assert not missing, f"hooks missing from docs/hooks.md (add a '## `name(args)`' section): {missing}"
    wrong = {name: (docs[name], params) for name, params in hookspecs().items() if docs[name] != params}
    assert not wrong, f"docs/hooks.md shows other parameters than metazoo/hookspecs.py: {wrong}"


def test_no_stale_hook_is_documented():
    stale = sorted(set(documented()) - set(hookspecs()))
    assert not stale, f"docs/hooks.md documents hooks that metazoo/hookspecs.py does not define: {stale}"


def test_the_plugin_guide_names_every_hook():
    guide = (ROOT / "docs" / "writing-plugins.md").read_text()
    assert [h for h in hookspecs() if h not in guide] == []
