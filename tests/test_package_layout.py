"""The orchestrator's rooms (docs/orchestrator.md, "Where things live"): no import circle anywhere in
the package, nothing imports the command line, the run core imports neither the exchange with
other engines nor the campaigns, and the orchestrator imports no slave's code. Imports inside
functions count: a lazy import is still a circle."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("orchestrator", "plant_fmu", "controller_fmu", "trajectory_fmu", "fmu_build", "slave_support")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_imports(path: Path, known: set) -> set:
    """Project modules imported anywhere in the file (top level or inside functions)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        found |= {name for name in names if name in known}
    return found


def import_graph() -> dict:
    files = [p for package in PACKAGES for p in (REPO / package).rglob("*.py")]
    known = {module_name(p) for p in files}
    graph = {}
    for path in files:
        # A package's __init__ is imported with any of its modules; it is not a dependency edge.
        graph[module_name(path)] = {m for m in project_imports(path, known) if not module_name(path).startswith(m + ".")}
    return graph


def find_cycle(graph: dict):
    state = {}  # module -> 1 on the current path, 2 done

    def visit(node, path):
        state[node] = 1
        for target in sorted(graph.get(node, ())):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state:
                cycle = visit(target, path + [target])
                if cycle:
                    return cycle
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            cycle = visit(start, [start])
            if cycle:
                return cycle
    return None


def test_no_import_circle_in_the_project():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_the_cycle_finder_sees_a_circle_through_a_lazy_import():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_nothing_imports_the_command_line():
    users = sorted(m for m, targets in import_graph().items() if "orchestrator.cli" in targets)
    assert users == []


def test_the_run_core_does_not_reach_into_the_other_rooms():
    graph = import_graph()
    leaks = sorted((m, t) for m, targets in graph.items() if m.startswith("orchestrator.core")
                   for t in targets if t.startswith(("orchestrator.exchange", "orchestrator.campaigns", "orchestrator.options")))
    assert leaks == []


# The FMUs' own code: the orchestrator knows an FMU only through its modelDescription.xml. It may
# build FMUs (fmu_build, the command line's `build`), but never run a slave's code in-process.
SLAVE_PACKAGES = ("plant_fmu", "controller_fmu", "trajectory_fmu", "slave_support")


def imported_top_levels(path: Path) -> set:
    """Top-level names of every absolute import in the file (top level or inside functions)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


def test_the_orchestrator_imports_no_slave_code():
    leaks = sorted((module_name(path), name) for path in (REPO / "orchestrator").rglob("*.py")
                   for name in imported_top_levels(path) if name in SLAVE_PACKAGES)
    assert leaks == []


def test_a_run_does_not_import_importlib_metadata():
    """Only a run folder's manifest needs package versions; importing importlib.metadata was a
    fifth of the run core's import time (docs/performance.md, seventh round)."""
    import subprocess
    import sys

    code = ("import sys; from orchestrator.core.simulation import simulate; "
            "print('importlib.metadata' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
