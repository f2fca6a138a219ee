"""The style check: ruff (pyflakes, pycodestyle, import order) with the project's ruff.toml, over every
Python file git would commit."""
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    run = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '.'], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr


def test_ruff_sees_a_fault(tmp_path):
    (tmp_path / 'ruff.toml').write_text((ROOT / 'ruff.toml').read_text())
    (tmp_path / 'bad.py').write_text('import os\n' + 'x = 1  ' + '#' * 130 + '\n')
    run = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '.'], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1 and 'F401' in run.stdout and 'E501' in run.stdout
