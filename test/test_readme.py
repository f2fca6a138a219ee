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


def readme_commands():
    """{what: command} of the README's "The two commands" block (`    make demo     # fly ...`)."""
    block = README.split('## The two commands', 1)[1].split('\n## ', 1)[0]
    return {comment.split()[0]: command.strip()
            for command, comment in re.findall(r'^    (make [a-z-]+) +# (.+)$', block, re.M)}


def test_ci_runs_the_readme_set_up_and_test_command():
    commands = readme_commands()
    assert set(commands) == {'fly', 'every'} and commands['every'] == 'make test', commands
    steps = [line.strip() for line in (ROOT / '.ci' / 'run').read_text().splitlines()
             if line.strip() and not line.startswith('#')]
    assert steps[-2:] == ['make setup', commands['every']], steps


def test_the_core_api_example_runs_as_printed(capsys):
    block = README.split('## The core API', 1)[1]
    code = re.search(r'```python\n(.*?)```', block, re.S).group(1)
    exec(compile(code, 'README.md', 'exec'), {})
    printed = capsys.readouterr().out.split()
    assert printed[0] == 'ok', printed


def test_the_adding_a_model_example_is_the_shipped_model():
    """The README's worked example, run in models.py's namespace, behaves as models.velocity_setpoint."""
    import numpy as np

    from lcbf_core import models
    block = README.split('## Adding a robot model', 1)[1]
    code = re.search(r'```python\n(.*?)```', block, re.S).group(1)
    namespace = dict(vars(models), _REGISTRY={})
    exec(compile(code, 'README.md', 'exec'), namespace)
    example, shipped = namespace['_REGISTRY']['velocity_setpoint'](), models.get('velocity_setpoint')
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, u = rng.normal(size=6), rng.normal(size=3)
        np.testing.assert_allclose(example.dynamics(x, u), shipped.dynamics(x, u))
        np.testing.assert_allclose(example.state(example.body(x)), x)
        np.testing.assert_allclose(np.r_[example.body(x)[:2]], np.r_[shipped.body(x)[:2]])
    for axis in range(3):
        np.testing.assert_allclose(example.bang_bang(axis, -1, rng), shipped.bang_bang(axis, -1, rng))
    assert (example.position_index, example.velocity_commands) == (shipped.position_index, True)
    np.testing.assert_allclose(example.u_max, shipped.u_max)


def test_every_table_of_figures_names_the_command_that_produced_it():
    """A table of measured figures (any but the workspace, topic and parameter tables) is preceded, within its
    section, by the command that produced it: a make target, or a script or benchmark by its path."""
    lines = README.splitlines()
    for i, line in enumerate(lines):
        if not line.startswith('|') or lines[i - 1].startswith('|'):
            continue
        first = line.strip('|').split('|')[0].strip()
        if first in ('path', 'node', 'parameter'):
            continue
        start = max(j for j in range(i) if lines[j].startswith('## '))
        before = '\n'.join(lines[start:i])
        assert re.search(r'`make [a-z-]+`|`(bench|scripts)/[a-z_]+\.py`', before), \
            f'README line {i + 1}: the table "{first} ..." names no command that produced it'
