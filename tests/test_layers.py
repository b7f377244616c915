"""The layers point only down, and no module imports itself back (read from the source with ast).

    rank  layer                      may import
    0     shared_msgs                nothing of ours
    1     services.common            shared_msgs
    2     services.go2_model         the two above
    3     services.runtime           the three above
    4     services.<svc>.core        ranks 0-2 (never the runtime: cores are pure), its own core,
                                     and the cores listed in CORE_EDGES
    5     services.<svc> (the node,  ranks 0-3, its own package and the cores its core may use
          CLI, I/O)
    6     deploy                     every service, never bench
    7     bench                      everything above

Imports inside functions count the same as those at the top of a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OURS = ("shared_msgs", "services", "deploy", "bench")

# One service's core may use another's where they share a model: the simulated operator is
# the planner's own human model (eq. 4-6); the WBC follows the SRB MPC's gait and plan.
CORE_EDGES = {
    ("services.teleop.core", "services.planner.core"),
    ("services.wbc.core", "services.srb_mpc.core"),
    ("services.ros2_bridge.core", "services.teleop.core"),
}
LIBRARIES = ("services.common", "services.go2_model", "services.runtime")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, mod: str) -> set[tuple[str, tuple[str, ...]]]:
    """(module, names) of every import; names is () for ``import x.y``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out: set[tuple[str, tuple[str, ...]]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update((a.name, ()) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.add((target, tuple(a.name for a in node.names)))
    return {m for m in out if m[0].split(".")[0] in OURS}


def _graph() -> dict[str, set[str]]:
    files = [p for top in OURS for p in (REPO / top).rglob("*.py")]
    mods = {_module_name(p): p for p in files}

    def resolve(name: str) -> str | None:
        parts = name.split(".")
        while parts and ".".join(parts) not in mods:
            parts.pop()
        return ".".join(parts) or None

    g: dict[str, set[str]] = {}
    for mod, path in mods.items():
        deps = set()
        for target, names in _imports(path, mod):
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            # "from pkg import sub" depends on the submodule; any other name on the module itself
            found = subs + ([resolve(target)] if len(subs) < len(names) or not names else [])
            deps.update(d for d in found if d and d != mod)
        g[mod] = deps
    return g


def _layer(mod: str) -> tuple[int, str]:
    """(rank, unit): the unit is the package a module belongs to for the same-rank rules."""
    p = mod.split(".")
    if p[0] == "shared_msgs":
        return 0, "shared_msgs"
    if p[0] == "deploy":
        return 6, "deploy"
    if p[0] == "bench":
        return 7, "bench"
    if len(p) == 1:  # the services namespace package itself
        return 5, "services"
    unit = ".".join(p[:2])
    if unit in LIBRARIES:
        return {"services.common": 1, "services.go2_model": 2, "services.runtime": 3}[unit], unit
    if len(p) >= 3 and p[2] == "core":
        return 4, unit + ".core"
    return 5, unit


def _violation(src: str, dst: str) -> str | None:
    rs, us = _layer(src)
    rd, ud = _layer(dst)
    if us == ud or (rs == 5 and (ud == us + ".core" or (us + ".core", ud) in CORE_EDGES)):
        return None  # within one package, or a node using its own core (or one its core may use)
    if rs == 4 and ud == "services.runtime":
        return "a pure core imports the runtime"
    if rd > rs:
        return f"upward: rank {rs} imports rank {rd}"
    if rd == rs and (us, ud) not in CORE_EDGES:
        return f"sideways between {us} and {ud}"
    if rs == 5 and rd == 4:
        return f"a node imports another service's core ({ud})"
    return None


def test_imports_point_only_down():
    g = _graph()
    bad = sorted(f"{src} -> {dst}: {why}" for src, deps in g.items() for dst in deps if (why := _violation(src, dst)))
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_import_cycles():
    g = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    # a package's __init__ re-exporting its submodules is not a cycle of logic
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_rules_catch_what_they_should():
    assert _violation("services.wbc.core.controller", "services.runtime.node")
    assert _violation("services.srb_mpc.node", "services.wbc.core.state")
    assert _violation("services.srb_mpc.core.planner", "services.wbc.core.state")
    assert _violation("services.sim_bridge.node", "deploy.stack")
    assert _violation("shared_msgs.codec", "services.common.geometry")
    assert _violation("deploy.cli", "bench.planner")
    assert _violation("services.planner.node", "services.teleop.node")
    assert _violation("services.wbc.core.controller", "services.srb_mpc.core.gait") is None
    assert _violation("services.wbc.node", "services.wbc.core.controller") is None
    assert _violation("bench.eval_loco", "deploy.launcher") is None
