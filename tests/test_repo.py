"""The repository's promises to a newcomer: the README's commands are the ones CI runs."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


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


def test_every_readme_figure_exists():
    text = (ROOT / "README.md").read_text()
    for token in text.split("`"):
        if token.startswith("reports/") and token.endswith(".png"):
            assert (ROOT / token).is_file(), token


def test_the_math_modules_import_no_drake():
    """Pure-numpy layer: the core, the encoding, the decoding and the Riccati recursion."""
    import subprocess
    import sys

    code = (
        "import sys, cewrite_drake.core.cem, cewrite_drake.core.cost, cewrite_drake.core.frames, "
        "cewrite_drake.core.nullspace, cewrite_drake.core.rbf, cewrite_drake.encode, cewrite_drake.decode, "
        "cewrite_drake.lqr, cewrite_drake.data, cewrite_drake.artifacts\n"
        "print([m for m in sys.modules if m.split('.')[0] == 'pydrake'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
