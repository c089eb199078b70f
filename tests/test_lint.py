"""The code style that CI holds every change to: ruff's formatter and linter (settings in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, "src", "tests"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_the_code_is_formatted():
    result = _ruff("format", "--check")
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_finds_nothing():
    result = _ruff("check")
    assert result.returncode == 0, result.stdout + result.stderr
