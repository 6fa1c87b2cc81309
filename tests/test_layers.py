"""The architecture as a specification: dependencies point one way, and no module imports in a circle.

    core (geometry, trajectories, model, control, bounds, sim, planning, validation, files,
          crazyflie, and the shared errors, values, parameters)
      <- transport (backends, messages, bags, ...)
      <- plots
      <- node packages (planner_node, sim_node, controller_node, monitor_node, mocap_bridge, crazyflie_link)
      <- cli, launch

Every module's imports are read from its source (``ast``, module level and function level
alike, ``TYPE_CHECKING`` blocks included: a lazy import is still a dependency), so the test
sees what ``import`` would do without running anything.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NODE_PACKAGES = ("planner_node", "sim_node", "controller_node", "monitor_node", "mocap_bridge", "crazyflie_link")
CORE_PACKAGES = (
    "geometry",
    "trajectories",
    "model",
    "control",
    "bounds",
    "sim",
    "planning",
    "validation",
    "files",
    "crazyflie",
)
CORE_MODULES = ("errors", "values", "parameters", "lazy")
# The order of the core's chapters: a chapter imports only chapters before it (and itself).
CHAPTER_ORDER = (
    "geometry",
    "trajectories",
    "model",
    "control",
    "bounds",
    "files",
    "sim",
    "planning",
    "validation",
    "crazyflie",
)
BACKEND_LIBRARIES = (
    "rclpy",
    "rclpy_message_converter",
    "cyclonedds",
    "rosbags",
    "rosidl_runtime_py",
    "launch",
    "launch_ros",
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> Iterator[Path]:
    for top in ("quadsafe_ros", *NODE_PACKAGES, "msg_defs"):
        yield from sorted((ROOT / top).rglob("*.py"))


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    name = _module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            out.add(mod)
            # ``from pkg import sub`` imports the submodule pkg.sub when it is one
            for a in node.names:
                out.add(f"{mod}.{a.name}")
    return out


MODULES: dict[str, Path] = {_module_name(p): p for p in _sources()}
GRAPH: dict[str, set[str]] = {m: {d for d in _imports(p) if d in MODULES and d != m} for m, p in MODULES.items()}
RAW: dict[str, set[str]] = {m: _imports(p) for m, p in MODULES.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] in NODE_PACKAGES:
        return "node"
    if parts[0] == "msg_defs":
        return "msg_defs"
    if len(parts) == 1:
        return "package"
    if parts[1] in CORE_PACKAGES or parts[1] in CORE_MODULES:
        return "core"
    if parts[1] in ("transport", "plots", "cli"):
        return parts[1]
    return "package"  # __main__


def _top(dep: str) -> str:
    return dep.split(".")[0]


def test_the_layout_is_the_documented_one() -> None:
    """Every folder of the core exists and is a package; nothing else sits loose at the top."""
    pkg = ROOT / "quadsafe_ros"
    for chapter in CORE_PACKAGES:
        assert (pkg / chapter / "__init__.py").is_file(), chapter
    loose = {p.stem for p in pkg.glob("*.py")} - {"__init__", "__main__", *CORE_MODULES}
    assert not loose, f"modules outside the chapter folders: {sorted(loose)}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) == "core"))
def test_the_core_imports_no_transport_node_cli_plots_or_ros(module: str) -> None:
    bad = sorted(
        d
        for d in RAW[module]
        if _top(d) in BACKEND_LIBRARIES
        or _top(d) in NODE_PACKAGES
        or _top(d) == "msg_defs"
        or d.startswith(("quadsafe_ros.transport", "quadsafe_ros.cli", "quadsafe_ros.plots"))
        or _top(d) == "matplotlib"
    )
    assert not bad, f"{module} imports {bad}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) == "core"))
def test_a_chapter_imports_only_earlier_chapters(module: str) -> None:
    own = module.split(".")[1]
    if own not in CHAPTER_ORDER:
        return
    allowed = set(CHAPTER_ORDER[: CHAPTER_ORDER.index(own) + 1])
    bad = sorted(
        d
        for d in GRAPH[module]
        if d.startswith("quadsafe_ros.") and d.split(".")[1] in CHAPTER_ORDER and d.split(".")[1] not in allowed
    )
    assert not bad, f"{module} ({own}) imports later chapters: {bad}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) == "transport"))
def test_the_transport_imports_no_node_cli_or_plots(module: str) -> None:
    bad = sorted(
        d for d in RAW[module] if _top(d) in NODE_PACKAGES or d.startswith(("quadsafe_ros.cli", "quadsafe_ros.plots"))
    )
    assert not bad, f"{module} imports {bad}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) in ("core", "plots")))
def test_plots_and_core_import_no_rclpy_or_cyclonedds(module: str) -> None:
    assert not {d for d in RAW[module] if _top(d) in ("rclpy", "cyclonedds")}


def test_only_the_factory_knows_the_backends() -> None:
    """Outside ``transport/backends`` only ``transport/factory`` imports a backend module."""
    backends = "quadsafe_ros.transport.backends"
    offenders = sorted(
        m
        for m in MODULES
        if not m.startswith(backends)
        and m != "quadsafe_ros.transport.factory"
        and any(d.startswith(backends) for d in GRAPH[m])
    )
    assert not offenders, f"modules that know which backend runs: {offenders}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) == "node"))
def test_nodes_use_the_transport_interface_not_a_backend_or_the_cli(module: str) -> None:
    bad = sorted(
        d
        for d in RAW[module]
        if _top(d) in ("rclpy", "cyclonedds") or d.startswith(("quadsafe_ros.cli", "quadsafe_ros.transport.backends"))
    )
    assert not bad, f"{module} imports {bad}"


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each a circle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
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
                found.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return found


def _without_package_inits(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    # ``pkg/__init__.py`` re-exports its submodules, and a submodule importing a sibling
    # through ``from pkg.sibling import x`` also runs ``pkg/__init__`` first: that edge
    # submodule -> pkg is Python's package mechanics, not a design dependency.
    out = {}
    for m, deps in graph.items():
        out[m] = {d for d in deps if not (MODULES[d].name == "__init__.py" and m.startswith(d + "."))}
    return out


def test_no_import_circles() -> None:
    global GRAPH
    saved = GRAPH
    GRAPH = _without_package_inits(saved)
    try:
        cycles = _cycles()
    finally:
        GRAPH = saved
    assert not cycles, "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_module_aliases_of_project_modules() -> None:
    """``import quadsafe_ros.transport.qos as presets`` hides what a name is: use the module's own name."""
    offenders = []
    for m, p in MODULES.items():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for a in node.names:
                    full = a.name if isinstance(node, ast.Import) else f"{node.module}.{a.name}"
                    if a.asname and full in MODULES and a.asname != a.name.rsplit(".", 1)[-1]:
                        offenders.append(f"{m}: {full} as {a.asname}")
    assert not offenders, offenders


def test_one_array_alias() -> None:
    """``Array = NDArray[np.float64]`` is defined once, in quadsafe_ros.values."""
    defs = [
        m
        for m, p in MODULES.items()
        for node in ast.parse(p.read_text(encoding="utf-8")).body
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "Array" for t in node.targets)
    ]
    assert defs == ["quadsafe_ros.values"], defs


@pytest.mark.parametrize("package", ["quadsafe_ros." + c for c in CORE_PACKAGES] + ["quadsafe_ros.transport"])
def test_every_package_curates_its_public_names(package: str) -> None:
    """Each folder's ``__init__`` has a docstring (the map) and an explicit ``__all__`` of names it defines or imports."""
    tree = ast.parse(MODULES[package].read_text(encoding="utf-8"))
    assert ast.get_docstring(tree), f"{package} has no map docstring"
    names: set[str] = set()
    declared: list[str] | None = None
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            names.update(a.asname or a.name for a in node.names)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name) and t.id == "__all__":
                    declared = list(ast.literal_eval(node.value))
                elif isinstance(t, ast.Name):
                    names.add(t.id)
    assert declared, f"{package} has no __all__"
    missing = sorted(set(declared) - names)
    assert not missing, f"{package}.__all__ names what it does not import: {missing}"


def test_no_big_files_outside_tests() -> None:
    """A module over about 600 lines is usually several ideas: split it at its seams."""
    allowed = {
        # one idea each: the NatNet wire protocol, the cflib link state machine
        "mocap_bridge.natnet",
        "crazyflie_link.link",
    }
    big = sorted(
        f"{m} ({n} lines)"
        for m, p in MODULES.items()
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > 650 and m not in allowed
    )
    assert not big, big


def _loaded_after(statement: str, libraries: tuple[str, ...]) -> str:
    code = f"import sys\n{statement}\nprint(','.join(m for m in {libraries!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return out.stdout.strip()


def test_importing_the_transport_loads_no_backend_library() -> None:
    """A node pays for rclpy or cyclonedds only when the factory picks that backend."""
    assert _loaded_after("import quadsafe_ros.transport", ("rclpy", "cyclonedds", "rosbags")) == ""


def test_checking_a_plan_or_a_bound_loads_no_lp_or_optimizer() -> None:
    """The controller and monitor import the verifier and the bounds: cvxpy and scipy.optimize stay out."""
    statement = "import quadsafe_ros.planning.verifier, quadsafe_ros.bounds, quadsafe_ros.files"
    assert _loaded_after(statement, ("cvxpy", "scipy.optimize")) == ""
