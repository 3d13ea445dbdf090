"""The package layers, enforced by walking every module's imports (AST, no import needed).

core (the math) <- wire (MAVLink contract, mission files, geodesy) <- links (UDP, Zenoh)
<- service (wpt run) and analysis (summaries, tlogs, plots) <- cli; view (Foxglove and
MCAP) sits on core and wire, below the service, the commands and the simulator. The simulator
(sim_vehicle) builds on core, wire and links (and analysis' summaries), never on the service or
the `wpt` commands: what both command lines share lives in cmdline, below both. The service
never imports the simulator.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("wpt_service", "sim_vehicle")

#: Modules that do I/O or keep time: never imported by the pure core.
IO_MODULES = {
    "socket",
    "select",
    "selectors",
    "time",
    "threading",
    "asyncio",
    "subprocess",
    "multiprocessing",
    "pymavlink",
    "zenoh",
    "matplotlib",
    "logging",
}

#: layer -> internal packages it must not import
FORBIDDEN = {
    "wpt_service.core": (
        "wpt_service.wire",
        "wpt_service.links",
        "wpt_service.view",
        "wpt_service.service",
        "wpt_service.analysis",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.wire": (
        "wpt_service.links",
        "wpt_service.view",
        "wpt_service.service",
        "wpt_service.analysis",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.links": (
        "wpt_service.view",
        "wpt_service.service",
        "wpt_service.analysis",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.cmdline": (
        "wpt_service.view",
        "wpt_service.service",
        "wpt_service.analysis",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.analysis": (
        "wpt_service.view",
        "wpt_service.service",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.view": (
        "wpt_service.links",
        "wpt_service.service",
        "wpt_service.analysis",
        "wpt_service.cli",
        "sim_vehicle",
    ),
    "wpt_service.service": ("wpt_service.cli", "sim_vehicle"),
    "wpt_service.cli": ("sim_vehicle",),
    "sim_vehicle": ("wpt_service.service", "wpt_service.cli"),
}


def modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


def imports_of(path: Path) -> set[str]:
    """Every module an import statement in the file names (at any depth, incl. in functions)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def layer_of(module: str) -> str | None:
    matches = [layer for layer in FORBIDDEN if _under(module, layer)]
    return max(matches, key=len) if matches else None


def violations() -> list[str]:
    out = []
    for name, path in modules().items():
        layer = layer_of(name)
        if layer is None:
            continue
        for imp in sorted(imports_of(path)):
            bad = [f for f in FORBIDDEN[layer] if _under(imp, f)]
            if layer == "wpt_service.core" and imp.split(".")[0] in IO_MODULES:
                bad.append("I/O or a clock")
            if bad:
                out.append(f"{name} imports {imp} ({bad[0]})")
    return out


def test_every_module_belongs_to_a_layer() -> None:
    loose = [m for m in modules() if layer_of(m) is None and m not in PACKAGES]
    assert loose == [], f"modules outside the layers: {loose}"


def test_no_module_imports_against_the_layers() -> None:
    assert violations() == []


def test_the_walker_sees_a_forbidden_import(tmp_path: Path) -> None:
    """The checker itself: an import of socket in a function of a core module is found."""
    f = tmp_path / "m.py"
    f.write_text("def f():\n    import socket\n    from wpt_service.wire.codec import mavlink\n")
    assert {"socket", "wpt_service.wire.codec", "wpt_service.wire.codec.mavlink"} <= imports_of(f)


@pytest.mark.parametrize(
    "module",
    ["wpt_service.core.autopilot", "wpt_service.core.plant", "wpt_service.core.closed_loop"],
)
def test_loading_the_math_loads_no_mavlink_or_zenoh(module: str) -> None:
    code = (
        f"import sys, {module}; "
        "print(sorted(m for m in ('pymavlink', 'zenoh') if m in sys.modules))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    loaded = ast.literal_eval(r.stdout.strip())
    assert "pymavlink" not in loaded and "zenoh" not in loaded


def test_the_layout_table_lists_every_module() -> None:
    text = (ROOT / "docs" / "development.md").read_text()
    layout = text[text.index("## Layout") : text.index("## Libraries and why")]
    missing = [
        str(path.relative_to(ROOT))
        for path in modules().values()
        if path.name not in ("__init__.py", "__main__.py") and f"`{path.name}`" not in layout
    ]
    assert missing == [], f"add these to docs/development.md's layout table: {missing}"


def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports (at any depth, in functions too)."""
    mods = modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        deps = set()
        for imp in imports_of(path):
            target = imp  # `from a.b import c`: a.b.c when c is a module, else a.b
            while target and target not in mods:
                target = target.rpartition(".")[0]
            if target and target != name and not _under(name, target):
                deps.add(target)
        graph[name] = deps
    return graph


def _reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen: set[str] = set()
    todo = list(graph.get(start, ()))
    while todo:
        v = todo.pop()
        if v not in seen:
            seen.add(v)
            todo.extend(graph.get(v, ()))
    return seen


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The groups of more than one module that import each other (each sorted)."""
    reach = {v: _reachable(graph, v) for v in graph}
    out, done = [], set()
    for v in sorted(graph):
        group = {v} | {w for w in reach[v] if v in reach.get(w, set())}
        if v not in done and len(group) > 1:
            out.append(sorted(group))
        done |= group
    return out


def test_no_import_cycles_even_through_function_local_imports() -> None:
    assert import_cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]


def test_every_package_is_in_the_wheel() -> None:
    """pyproject.toml lists the packages by name: a new one missing there works in a checkout
    and is absent from an install (a container, a Dask worker)."""
    import tomllib

    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("__init__.py")
    }
    assert found - listed == set(), f"add to pyproject.toml's packages: {sorted(found - listed)}"
