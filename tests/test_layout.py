"""The package's shape (DESIGN.md): dem imports neither calib nor pipeline, calib does not
import pipeline; inside pipeline the layers only import downwards (inputs, then the pile
and calibration, the discrepancy workflow, the report, the main job, the CLI on top) and
no folder holds more than 10 modules."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: pipeline's layers, bottom up; a module may import its own layer and those below
LAYERS = [
    {"field", "soils", "effects", "io", "sites", "sitetemplate", "tables"},
    {"pile", "calibration", "tube"},  # tube: the 3D pile, on the 2D pile's site inputs
    {"discrepancy"},
    {"report", "band"},  # the uncertainty band reads runs as the report does
    {"run"},
    {"cli"},
]


def _module(path: Path) -> list[str]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def _imports(path: Path) -> list[list[str]]:
    """Every jackdem module ``path`` imports, as parts under jackdem ([pipeline, pile, ...])."""
    here = _module(path)
    package = here if path.name == "__init__.py" else here[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = base + (node.module.split(".") if node.module else [])
            elif node.module and node.module.startswith("jackdem."):
                target = node.module.split(".")[1:]
            else:
                continue
            found.append(target)
        elif isinstance(node, ast.Import):
            found += [a.name.split(".")[1:] for a in node.names
                      if a.name.startswith("jackdem.")]
    return found


def _files(folder: str):
    return sorted((ROOT / folder).rglob("*.py"))


def test_dem_and_calib_import_no_package_above_them():
    for folder, banned in (("dem", {"calib", "pipeline"}), ("calib", {"pipeline"})):
        for path in _files(folder):
            bad = [t for t in _imports(path) if t and t[0] in banned]
            assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def _layer(parts: list[str]) -> int:
    name = parts[1] if len(parts) > 1 else "__init__"
    for k, layer in enumerate(LAYERS):
        if name in layer:
            return k
    raise AssertionError(f"pipeline.{name} is in no layer of this test")


def test_pipeline_imports_only_run_down_its_layers():
    for path in _files("pipeline"):
        here = _module(path)
        if len(here) == 1:
            continue  # pipeline/__init__.py
        for target in _imports(path):
            if target[:1] != ["pipeline"] or len(target) < 2:
                continue
            assert _layer(target) <= _layer(here), (
                f"{path.relative_to(ROOT)} imports {'.'.join(target)}, a layer above it")


def test_no_pipeline_folder_holds_more_than_ten_modules():
    for folder in [ROOT / "pipeline"] + [p for p in (ROOT / "pipeline").iterdir()
                                          if p.is_dir() and (p / "__init__.py").exists()]:
        modules = [p for p in folder.glob("*.py") if p.name not in ("__init__.py",
                                                                   "__main__.py")]
        assert len(modules) <= 10, f"{folder.relative_to(ROOT)}: {len(modules)} modules"


def test_the_layer_test_sees_real_imports():
    """A check that found no imports would pass on anything."""
    run = _imports(ROOT / "pipeline" / "run.py")
    assert ["pipeline", "pile", "jacking"] in run and ["calib", "biaxial"] in run


def test_readme_gives_the_two_commands_and_ci_runs_its_test_command():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    readme = (root / "README.md").read_text().splitlines()
    first = readme[:readme.index("## Install")]  # the lines before any section
    commands = [line.strip() for line in first if line.startswith("    python3 -m pip")]
    assert len(commands) == 2  # run the main job; run the tests
    assert commands[0].endswith("&& jackdem run")
    ci = (root / ".ci" / "run").read_text().splitlines()
    assert ci[-1].strip() == commands[1]  # exactly the README's test command
    assert len(readme) <= 250  # a user's README; the studies live in docs/studies/


def test_benchmarks_readme_is_an_index_of_short_study_pages():
    """benchmarks/README.md lists the scripts and links every page of docs/studies/; each
    page holds one study in at most 300 lines (issue 42)."""
    import re

    index = (ROOT / "benchmarks" / "README.md").read_text()
    links = re.findall(r"\(\.\./docs/studies/([\w-]+\.md)\)", index)
    pages = sorted(p.name for p in (ROOT / "docs" / "studies").glob("*.md"))
    assert links and sorted(links) == pages
    for name in pages:
        assert len((ROOT / "docs" / "studies" / name).read_text().splitlines()) <= 300, name
    assert len(index.splitlines()) <= 100


def test_no_module_imports_itself_round_a_circle():
    """No import circle between jackdem's modules, counting imports inside functions
    (issue 42: detection <-> workflow and parts <-> section were dodged that way)."""
    modules = {tuple(_module(p)): p for folder in ("dem", "calib", "pipeline")
               for p in _files(folder)}
    # `from . import checkpoint` names the package; a package importing its submodules is
    # not a circle with them
    graph = {m: {tuple(t) for t in _imports(p) if tuple(t) in modules and tuple(t) != m
                 and tuple(t) != m[:len(t)]}
             for m, p in modules.items()}
    state: dict = {}

    def visit(m, path):
        state[m] = "open"
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                raise AssertionError("import circle: " + " -> ".join(
                    ".".join(x) for x in path[path.index(n):] + [n]))
            if n not in state:
                visit(n, path + [n])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
