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


def test_the_readme_factor_graph_example_runs(tmp_path):
    import subprocess
    import sys

    from f3dsg.corruption import corrupt
    from f3dsg.floorplan import derive_scene, generate_floorplan
    from f3dsg.scene import write_scene

    readme = (ROOT / "README.md").read_text()
    example = readme.split("## Factors for GTSAM", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    scene = corrupt(derive_scene(generate_floorplan("rect", seed=2)), "frontend", seed=2)
    write_scene(scene, tmp_path / "f3dsg-demo" / "planes" / "scene.json")
    check = ("\nassert graph.size() == len(concepts.rooms) + len(concepts.walls) > 10\n"
             "print(graph.size(), graph.error(values))\n")
    result = subprocess.run([sys.executable, "-c", example + check], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    size, error = map(float, result.stdout.strip().splitlines()[-1].split())
    # the example starts at the detector's centroids, which the learned factors reproduce up to the MC mean's
    # difference from the dropout-free Met-GNN: well within each covariance, so error = ½Σχ² < size (E[χ²₂] = 2)
    assert 0.0 < error < size
