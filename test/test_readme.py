"""The README is the front door: its parameter tables and commands must match the code."""
import importlib.util
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_parameter_tables_match_the_declarations():
    spec = importlib.util.spec_from_file_location('param_tables', ROOT / 'scripts' / 'param_tables.py')
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    for section in tables.SECTIONS:
        assert tables.table(section) in README, f'README table for {section} is out of date: ' \
                                                 f'run scripts/param_tables.py'


def test_make_targets_in_the_readme_exist():
    makefile = (ROOT / 'Makefile').read_text()
    named = re.findall(r'`make ([a-z]+)', README) + re.findall(r'^ +make ([a-z]+)', README, re.M)
    for target in sorted(set(named)):
        assert re.search(rf'^{target}:', makefile, re.M), f'README names `make {target}`, Makefile has none'


def test_ci_runs_the_readme_test_command():
    assert 'make test' in README
    assert 'make test' in (ROOT / '.ci' / 'run').read_text()
