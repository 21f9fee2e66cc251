"""The linter is part of the test suite: a lint error fails the build like a test does."""

import shutil
import subprocess

from rosharness import REPO_ROOT


def test_ruff_clean():
    ruff = shutil.which('ruff')
    assert ruff, 'ruff is not installed: it is in requirements.txt'
    result = subprocess.run([ruff, 'check', '--no-cache', '.'], cwd=REPO_ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
