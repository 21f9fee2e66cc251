"""README's kinematics commands run verbatim in a fresh shell that sourced scripts/env.sh."""

from __future__ import annotations

import re
import subprocess

import pytest

from rosharness import REPO_ROOT


def _kinematics_commands() -> list[str]:
    text = (REPO_ROOT / 'README.md').read_text()
    block = re.search(r'Kinematics alone, with no\s+robot:\s*```bash\n(.*?)```', text, re.S)
    assert block, 'README lost its kinematics command block'
    return [line.split('#')[0].strip() for line in block.group(1).splitlines()
            if line.strip()]


def test_readme_lists_kinematics_commands():
    commands = _kinematics_commands()
    assert len(commands) >= 4 and all(c.startswith('door_trials ') for c in commands)


@pytest.mark.parametrize('command', _kinematics_commands())
def test_readme_kinematics_command_runs_verbatim(command, tmp_path):
    result = subprocess.run(
        ['bash', '--noprofile', '--norc', '-c',
         f'source {REPO_ROOT}/scripts/env.sh && cd {tmp_path} && {command}'],
        capture_output=True, text=True, timeout=120,
        env={'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path)})
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() or any(tmp_path.iterdir()), 'printed and wrote nothing'
