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


def test_the_readme_python_example_runs(tmp_path):
    import subprocess
    import sys

    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene, generate_floorplan
    from f3dsg.scene import write_scene

    readme = (ROOT / "README.md").read_text()
    example = readme.split("## Python example", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    scene = corrupt(derive_scene(generate_floorplan("rect", seed=2)), "frontend", seed=2)
    write_scene(scene, tmp_path / "f3dsg-demo" / "planes" / "scene.json")
    check = (
        "\nconcept_count = len(concepts.rooms) + len(concepts.walls)\n"
        "assert concept_count > 10\n"
        "assert graph.size() == concept_count + 1 + len(scene.planes)  # concept factors, the pose prior, planes\n"
        "print(concept_count, graph.error(values), graph.error(estimate))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", example + check], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    concept_count, initial, optimised = map(float, result.stdout.strip().splitlines()[-1].split())
    # the example starts at the measured planes and at the detector's centroids, which the learned factors reproduce
    # up to the MC mean's difference from the dropout-free Met-GNN: well within each covariance, so the initial
    # error = ½Σχ² < the number of concept factors (E[χ²₂] = 2); the plane measurements add nothing at the start
    assert 0.0 < initial < concept_count
    assert optimised <= initial


def test_the_help_lists_the_commands_in_the_readme_order():
    from f3dsg.cli import build_parser

    table = (ROOT / "README.md").read_text().split("## Command line", 1)[1].split("\n\n", 2)[1]
    in_readme = list(dict.fromkeys(row.split("`f3dsg ", 1)[1].split()[0].rstrip("`") for row in table.splitlines()[2:]))
    subcommands = next(a for a in build_parser()._actions if a.dest == "command")
    assert in_readme == list(subcommands.choices)
