"""The README's two set-up commands: the test one is exactly what CI runs, the demo one shares its set-up."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = "python3.11 -m venv .venv && .venv/bin/pip install -e '.[test]'"


def test_ci_runs_the_readme_test_command():
    lines = (ROOT / ".ci/run").read_text().splitlines()
    commands = [line for line in lines if line and not line.startswith(("#", "set ", "cd "))]
    readme = (ROOT / "README.md").read_text()
    assert commands == [f"{SETUP} && .venv/bin/python -m pytest -n 2"]
    assert commands[0] in readme
    assert f"{SETUP} && .venv/bin/f3dsg demo" in readme
