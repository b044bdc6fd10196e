"""The import graph of src/: no cycle between modules, packages import only downward.

Every module under src/<package>/<package>/ is parsed with ``ast`` (nothing is imported), and
every ``import`` / ``from ... import`` anywhere in it counts: module level, inside functions, and
under ``if TYPE_CHECKING:`` alike, since a lazy or typing-only import is still a dependency that
hides a cycle. ``from pkg import name`` is an edge to ``pkg.name`` when that is a module of ours,
otherwise to ``pkg`` itself. The implicit import of a parent package's ``__init__`` is not an edge.

The layering (issue #11): exo_dynamics imports nothing of ours; then exo_ros_common <
exo_gait_player < exo_control < exo_human < exo_sim < exo_study < exo_bag < exo_analysis < exo_bringup,
each importing only packages before it, except exo_human (the coupled plant, issue #23), which may
import exo_dynamics and exo_control.laws only (its compiled loop calls the registered laws, as
exo_sim's engine does; no ROS, no gait player), and exo_bag, which may import exo_ros_common and
exo_dynamics.errors only (a bag tool never depends on the model).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

ORDER = ("exo_dynamics", "exo_ros_common", "exo_gait_player", "exo_control", "exo_human", "exo_sim", "exo_study",
         "exo_bag", "exo_analysis", "exo_bringup")

# Package -> the modules of ours (or whole packages, by package name) it may import.
ALLOWED: dict[str, tuple[str, ...]] = {p: ORDER[:i] for i, p in enumerate(ORDER)}
ALLOWED["exo_bag"] = ("exo_ros_common", "exo_dynamics.errors")
ALLOWED["exo_human"] = ("exo_dynamics", "exo_control.laws")


def _module_files() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg in ORDER:
        root = SRC / pkg / pkg
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(SRC / pkg).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _module_files()


def _is_package(mod: str) -> bool:
    return MODULES[mod].name == "__init__.py"


def _resolve(mod: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = mod.split(".")
    if not _is_package(mod):
        base = base[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _ours(name: str) -> str | None:
    """The module of ours that importing ``name`` loads last (longest known prefix)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in MODULES:
            return cand
    return None


def imports_of(mod: str) -> dict[str, set[str]]:
    """Imported module of ours -> {'line N', ...} for one module; also third-party top names."""
    tree = ast.parse(MODULES[mod].read_text(encoding="utf-8"), filename=str(MODULES[mod]))
    found: dict[str, set[str]] = {}

    def add(target: str, line: int) -> None:
        found.setdefault(target, set()).add(f"line {line}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(mod, node)
            for alias in node.names:
                full = f"{base}.{alias.name}" if base else alias.name
                add(full if full in MODULES else base, node.lineno)
    return found


def graph() -> dict[str, dict[str, set[str]]]:
    """Module -> {module of ours it imports -> where}."""
    g: dict[str, dict[str, set[str]]] = {}
    for mod in MODULES:
        edges: dict[str, set[str]] = {}
        for name, where in imports_of(mod).items():
            target = _ours(name)
            if target is not None and target != mod:
                edges.setdefault(target, set()).update(where)
        g[mod] = edges
    return g


def third_party_of(package: str) -> set[str]:
    """Top-level names a package imports that are neither ours nor the standard library."""
    import sys
    names: set[str] = set()
    for mod in MODULES:
        if mod.split(".")[0] != package:
            continue
        for name in imports_of(mod):
            top = name.split(".")[0]
            if not top or top in ORDER or top in sys.stdlib_module_names or top == "__future__":
                continue
            names.add(top)
    return names


def _cycles(g: dict[str, dict[str, set[str]]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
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
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_every_package_is_seen():
    tops = {m.split(".")[0] for m in MODULES}
    assert tops == set(ORDER)
    assert "exo_bag.writer" in MODULES and "exo_dynamics.model" in MODULES


def test_resolution_of_relative_and_absolute_imports():
    g = graph()
    # `from . import cdr` in exo_bag.reader is an edge to the module exo_bag.cdr
    assert "exo_bag.cdr" in g["exo_bag.reader"]
    # `from exo_dynamics.errors import ...` is an edge to that module, not the package
    assert "exo_dynamics.errors" in g["exo_bag.errors"]


def test_no_import_cycle():
    g = graph()
    cycles = _cycles(g)
    detail = []
    for comp in cycles:
        members = set(comp)
        for a in comp:
            for b, where in sorted(g[a].items()):
                if b in members:
                    detail.append(f"  {a} -> {b} ({', '.join(sorted(where))})")
    assert not cycles, "import cycles:\n" + "\n".join(
        [" <-> ".join(c) for c in cycles] + detail)


def test_packages_import_only_downward():
    bad = []
    for mod, edges in graph().items():
        pkg = mod.split(".")[0]
        for target, where in sorted(edges.items()):
            tpkg = target.split(".")[0]
            if tpkg == pkg:
                continue
            ok = any(target == a or target.startswith(a + ".") for a in ALLOWED[pkg])
            if not ok:
                bad.append(f"{mod} -> {target} ({', '.join(sorted(where))})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


# --------------------------------------------------------------------------------------------
# Declared dependencies: setup.py install_requires and package.xml exec_depend
# --------------------------------------------------------------------------------------------

# Import name -> (pip requirement, rosdep key or None when pip-only).
PYTHON_LIBS: dict[str, tuple[str, str | None]] = {
    "numpy": ("numpy", "python3-numpy"),
    "yaml": ("PyYAML", "python3-yaml"),
    "scipy": ("scipy", "python3-scipy"),
    "matplotlib": ("matplotlib", "python3-matplotlib"),
    "numba": ("numba", "python3-numba"),
    "pyarrow": ("pyarrow", None),
    "ezc3d": ("ezc3d", None),
    "mcap": ("mcap", None),
    "mcap_ros2": ("mcap-ros2-support", None),
    "zstandard": ("zstandard", None),
    "lz4": ("lz4", None),
    "rosbags": ("rosbags", None),
    "dask": ("dask", None),
    "distributed": ("distributed", None),
}
# ROS 2 packages: exec_depend only (not pip-installable). Message packages may also be needed
# without an import (type names, share/<pkg>/msg files), so package.xml may list more of them.
ROS_PACKAGES = frozenset({"rclpy", "std_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs", "geometry_msgs",
                          "builtin_interfaces", "rcl_interfaces", "launch", "launch_ros",
                          "ament_index_python"})


def _install_requires(package: str) -> set[str]:
    tree = ast.parse((SRC / package / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return {str(v).split("=")[0].split("<")[0].split(">")[0].strip()
                    for v in ast.literal_eval(node.value)} - {"setuptools"}
    return set()


def _exec_depends(package: str) -> set[str]:
    import xml.etree.ElementTree as ET
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)}


def _ours_imported(package: str) -> set[str]:
    return {t.split(".")[0] for mod, edges in graph().items() if mod.split(".")[0] == package
            for t in edges} - {package}


def test_declared_dependencies_of_ours_match_the_imports():
    bad = []
    for pkg in ORDER:
        used = _ours_imported(pkg)
        for where, declared in (("setup.py install_requires", _install_requires(pkg)),
                                ("package.xml exec_depend", _exec_depends(pkg))):
            declared = declared & set(ORDER)
            if declared != used:
                bad.append(f"{pkg} {where}: missing {sorted(used - declared)}, "
                           f"not imported {sorted(declared - used)}")
    assert not bad, "\n".join(bad)


def test_declared_third_party_dependencies_match_the_imports():
    bad = []
    for pkg in ORDER:
        imported = third_party_of(pkg)
        unknown = imported - set(PYTHON_LIBS) - ROS_PACKAGES
        if unknown:
            bad.append(f"{pkg}: imports {sorted(unknown)}, not in PYTHON_LIBS or ROS_PACKAGES")
        libs = imported & set(PYTHON_LIBS)
        pip = _install_requires(pkg) - set(ORDER)
        want_pip = {PYTHON_LIBS[n][0] for n in libs}
        if pip != want_pip:
            bad.append(f"{pkg} setup.py install_requires: missing {sorted(want_pip - pip)}, "
                       f"not imported {sorted(pip - want_pip)}")
        xml = _exec_depends(pkg)
        want_keys = {PYTHON_LIBS[n][1] for n in libs if PYTHON_LIBS[n][1]}
        keys = {d for d in xml if d.startswith("python3-")}
        if keys != want_keys:
            bad.append(f"{pkg} package.xml python3-* exec_depend: missing "
                       f"{sorted(want_keys - keys)}, not imported {sorted(keys - want_keys)}")
        ros_missing = (imported & ROS_PACKAGES) - xml
        if ros_missing:
            bad.append(f"{pkg} package.xml exec_depend: missing {sorted(ros_missing)}")
    assert not bad, "\n".join(bad)
