"""The repository's promises: the README's commands are the ones CI runs, and the layers import downward."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "cewrite_drake"

#: The layers, bottom first: a module may import only from its own layer or the ones before it.
LAYERS = [
    ("cewrite_drake", "cewrite_drake.errors"),  # the package face (version) and the one error type
    ("cewrite_drake.numerics",),
    ("cewrite_drake.files", "cewrite_drake.artifacts", "cewrite_drake.yamltext"),  # the output contract, the artifacts, YAML text checks
    ("cewrite_drake.learning",),
    ("cewrite_drake.robots",),
    ("cewrite_drake.plots",),
    ("cewrite_drake.simulation",),
    ("cewrite_drake.sweeps",),
    ("cewrite_drake.api", "cewrite_drake.cli", "cewrite_drake.record"),  # the interfaces (record: a page for a person)
    ("cewrite_drake.studies",),  # for studies, benchmarks and tests: nothing of the product imports it
]
#: The layers that must not import pydrake (nor anything above them).
PURE = ("cewrite_drake.numerics", "cewrite_drake.files", "cewrite_drake.artifacts", "cewrite_drake.yamltext",
        "cewrite_drake.learning")


def _code_lines(text):
    return [line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text().splitlines()
    blocks = [i for i, line in enumerate(readme[:12]) if line.startswith("```bash")]
    assert len(blocks) >= 2, "the README must open with two command blocks"
    setup_and_run = readme[blocks[0] + 1]
    setup_and_test = readme[blocks[1] + 1]
    assert "pip install -e ." in setup_and_run and "cewrite demo" in setup_and_run
    assert '.[test]' in setup_and_test and "pytest" in setup_and_test
    ci = _code_lines((ROOT / ".ci" / "run").read_text())
    assert setup_and_test in ci, "'.ci/run' must run the README's test command verbatim"


def test_every_file_the_readme_names_exists():
    """In backticks, or as a Markdown link (in the README and the documents of docs/)."""
    import re

    text = (ROOT / "README.md").read_text()
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)", page.read_text()):
            if not target.startswith("http"):
                assert (page.parent / target).exists(), f"{page.name}: {target}"
    for token in text.split("`"):
        if token.startswith(("reports/", "docs/", "examples/", "benchmarks/")) and " " not in token:
            assert (ROOT / token.split("#")[0]).exists(), token


def _modules():
    mods = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = f
    return mods


def _imports(name, path, mods):
    """Every cewrite_drake module ``name`` imports, at any depth of its code (functions included)."""
    is_pkg = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = name.split(".")
            if node.level:
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            targets = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
        found |= {t for t in targets if t in mods and t != name and not name.startswith(t + ".")}
    return found


def _layer(name):
    best = None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and (best is None or len(p) >= best[1]):
                best = (i, len(p))
    return best[0]


def test_imports_point_downward_and_form_no_cycle():
    mods = _modules()
    graph = {m: _imports(m, f, mods) for m, f in mods.items()}
    upward = [(m, t) for m, ts in graph.items() for t in ts if _layer(t) > _layer(m)]
    assert not upward, f"imports that point up a layer: {upward}"
    # No cycle between modules (package faces that re-export are the only exception allowed).
    state = {}

    def visit(m, stack):
        state[m] = "open"
        for t in graph[m]:
            if mods[t].name == "__init__.py":
                continue
            if state.get(t) == "open":
                raise AssertionError(f"import cycle: {' -> '.join(stack[stack.index(t):] + [t])}")
            if t not in state:
                visit(t, stack + [t])
        state[m] = "done"

    for m in graph:
        if m not in state:
            visit(m, [m])


def test_no_module_of_the_product_imports_the_studies():
    mods = _modules()
    importers = [m for m, f in mods.items() if "cewrite_drake.studies" in _imports(m, f, mods)]
    assert importers == []


@pytest.mark.parametrize("layer", PURE)
def test_the_pure_layers_import_no_drake(layer):
    """numerics, artifacts and learning run without pydrake (checked in a fresh interpreter)."""
    names = [m for m in _modules() if m == layer or m.startswith(layer + ".")]
    code = f"import sys, {', '.join(names)}\nprint(sorted({{m.split('.')[0] for m in sys.modules}} & {{'pydrake', 'matplotlib'}}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_models_and_scenarios_are_package_data():
    """The files a plain (non-editable) install must carry are reached through the package, not the tree."""
    from importlib.resources import files

    models = files("cewrite_drake.models")
    for name in ("package.xml", "kuka/iiwa14_pen.urdf", "kuka/table.sdf", "allegro/allegro_hand_right.urdf",
                 "allegro/writing_table.sdf"):
        assert models.joinpath(name).is_file(), name
    assert sorted(p.name for p in files("cewrite_drake.scenarios").iterdir() if p.name.endswith(".yaml")) == sorted(
        p.name for p in (ROOT / "diagrams").glob("*.yaml"))


def test_an_installed_copy_runs_from_elsewhere_with_its_own_models_and_scenarios(tmp_path):
    """What a plain (non-editable) install lays out: setuptools' build_py of a copy of the tree
    (the step that fills the wheel), imported from an unrelated folder, parses its own models
    and finds its shipped scenarios, not the source tree's."""
    import os
    import shutil

    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "build", "*.egg-info",
                                                             "__pycache__", ".hypothesis", ".pytest_cache"))
    lib = tmp_path / "lib"
    subprocess.run([sys.executable, "-c", "import setuptools; setuptools.setup()", "-q", "build_py", "--build-lib",
                    str(lib)], cwd=src, check=True, capture_output=True)
    shutil.rmtree(src)  # nothing may be found beside a source tree
    code = (
        "import cewrite_drake, json\n"
        "from cewrite_drake.robots.models import models_dir\n"
        "from cewrite_drake.robots.kuka.model import make_controller_plant\n"
        "from cewrite_drake.robots.allegro.model import hand_plant\n"
        "from cewrite_drake.simulation.scenario import load_scenario, shipped_scenarios\n"
        "from cewrite_drake.record import check_settings, page_html\n"
        "assert b'setPointerCapture' in page_html(check_settings('t', 1, 2, 'x.csv'))\n"
        "names = sorted(shipped_scenarios())\n"
        "robots = [load_scenario(n).robot_name for n in names]\n"
        "print(json.dumps([cewrite_drake.__file__, str(models_dir()), names, robots,"
        " make_controller_plant().num_positions(), hand_plant().num_positions()]))\n"
    )
    run_dir = tmp_path / "elsewhere"
    run_dir.mkdir()
    env = dict(os.environ, PYTHONPATH=str(lib))
    out = subprocess.run([sys.executable, "-c", code], cwd=run_dir, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    import json

    package_file, models, names, robots, n_arm, n_hand = json.loads(out.stdout)
    assert package_file.startswith(str(lib)) and models.startswith(str(lib))
    assert (lib / "cewrite_drake" / "static" / "record.html").is_file()  # the page of cewrite record
    assert names == sorted(p.stem for p in (ROOT / "diagrams").glob("*.yaml"))
    assert sorted(set(robots)) == ["allegro", "kuka"] and (n_arm, n_hand) == (7, 16)


def test_every_report_is_named_by_a_regeneration_step():
    # benchmarks/regenerate_reports.py: each reports/*.md is written by a step (outputs) or by
    # hand from what a step prints (by_hand); a report's hand-written section it appends exists.
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import regenerate_reports
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    steps = regenerate_reports._steps()
    named = {name for s in steps for name in (*s.outputs, *s.by_hand)}
    reports = {p.name for p in (ROOT / "reports").glob("*.md")}
    assert reports - named == set()
    assert len({s.name for s in steps}) == len(steps)
    for s in steps:
        assert not set(s.outputs) & set(s.by_hand), s.name
        for command in s.commands:
            if command[0] == "append":
                assert (ROOT / command[1]).is_file(), command
                assert Path(command[2]).name in s.outputs, command
