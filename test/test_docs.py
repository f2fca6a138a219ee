"""The README and the guides in docs/ must match the code: their parameter tables, the commands they show
(run when marked `<!-- runs in make test -->`, else every name in them checked: executables, parameter files,
parameters, make targets, scripts, message types, lcbf-sim's options), and the figures' commands."""
import ast
import importlib
import importlib.util
import pathlib
import re
import shlex
import subprocess

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()
PAGES = {path.relative_to(ROOT).as_posix(): path.read_text()
         for path in [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))}
RUNS = '<!-- runs in make test -->'
SHELL_WORDS = ('ros2', 'make', 'python', 'lcbf-sim', 'CONFIG=', '.', 'for', 'pip', 'colcon', 'rosdep', 'install/',
               'source', 'export', 'cd', '.venv/')


def blocks(text):
    """(language, code, marked runnable) of each fenced block and each block indented by 4 spaces after a blank
    line; an indented block's language is 'shell' when it starts with a command, else 'text'."""
    out, lines, i = [], text.split('\n'), 0
    while i < len(lines):
        marked = i > 0 and lines[i - 1].strip() == RUNS
        fence = re.match(r'^```(\w*)\s*$', lines[i])
        if fence:
            j = lines.index('```', i + 1) if '```' in lines[i + 1:] else len(lines)
            out.append((fence.group(1) or 'text', '\n'.join(lines[i + 1:j]), marked))
            i = j + 1
        elif lines[i].startswith('    ') and (i == 0 or not lines[i - 1].strip() or marked):
            j = i
            while j < len(lines) and (lines[j].startswith('    ') or not lines[j].strip() and j + 1 < len(lines)
                                      and lines[j + 1].startswith('    ')):
                j += 1
            code = '\n'.join(line[4:] for line in lines[i:j])
            language = 'shell' if code.split(None, 1)[0].startswith(SHELL_WORDS) else 'text'
            if language == 'text' and re.match(r'^[a-z_]+:', code):
                language = 'yaml'
            out.append((language, code, marked))
            i = j
        else:
            i += 1
    return out


def all_blocks(language):
    return [(page, code, marked) for page, text in PAGES.items() for lang, code, marked in blocks(text)
            if lang == language]


def executables():
    """{package: its console scripts}, from each setup.py."""
    found = {}
    for setup in ROOT.glob('src/*/setup.py'):
        found[setup.parent.name] = set(re.findall(r"'([a-z_-]+) = [a-z_.]+:main'", setup.read_text()))
    return found


def make_targets():
    return set(re.findall(r'^([a-z-]+):', (ROOT / 'Makefile').read_text(), re.M))


def parameter_names():
    from lcbf_core.params import SECTIONS
    return {p.name for params in SECTIONS.values() for p in params}


def sim_options():
    from lcbf_core import cli
    return {option for action in cli.parser()._actions for option in action.option_strings}


def check_names(page, command):
    """Every name `command` (one shell command line) uses exists; returns what it checked, for the test."""
    words = shlex.split(command, comments=True, posix=True)
    checked = []
    if not words:
        return checked
    programs, targets = executables(), make_targets()
    for i, word in enumerate(words):
        where = f'{page}: `{command.strip()}`'
        if word == 'run' and i > 0 and words[i - 1] == 'ros2' and words[i + 1] in programs \
                and '$' not in words[i + 2]:
            assert words[i + 2] in programs[words[i + 1]], f'{where}: {words[i + 1]} has no {words[i + 2]}'
            checked.append(words[i + 2])
        if word == 'make' and i + 1 < len(words) and not words[i + 1].startswith('-'):
            assert words[i + 1] in targets, f'{where}: no make target {words[i + 1]}'
            checked.append(words[i + 1])
        config = re.match(r'^(?:\$CONFIG|config)/(.+\.yaml)$', word)
        if config:
            assert (ROOT / 'config' / config.group(1)).is_file(), f'{where}: no config/{config.group(1)}'
            checked.append(word)
        if re.match(r'^(scripts|bench|test)/[\w/]+\.py$', word):
            assert (ROOT / word).is_file(), f'{where}: no {word}'
            checked.append(word)
        installed = re.match(r'^install/(\w+)/lib/\w+/([\w-]+)$', word)
        if installed:
            assert installed.group(2) in programs[installed.group(1)], f'{where}: no executable {word}'
            checked.append(word)
        if word == '-p' and ':=' in words[i + 1] and words[0] == 'ros2' and words[2] in ('lcbf_ros', 'lcbf_tello'):
            name = words[i + 1].split(':=')[0]
            assert name in parameter_names(), f'{where}: no parameter {name}'
            checked.append(name)
        message = re.match(r'^(\w+_msgs|std_srvs)/(msg|srv)/(\w+)$', word)
        if message:
            module = importlib.import_module(f'{message.group(1)}.{message.group(2)}')
            assert hasattr(module, message.group(3)), f'{where}: no {word}'
            checked.append(word)
        if words[0] == 'lcbf-sim' and word.startswith('--'):
            assert word in sim_options(), f'{where}: lcbf-sim has no {word}'
            checked.append(word)
    return checked


def command_lines(code):
    """The block's commands, continuation lines joined, the brackets of a usage line dropped."""
    return [line for line in code.replace('\\\n', ' ').split('\n') if line.strip() and not line.startswith('#')]


def test_every_command_shown_names_what_exists():
    checked = []
    for page, code, marked in all_blocks('shell'):
        for line in command_lines(code):
            checked += check_names(page, line.replace('[', ' ').replace(']', ' ').replace('|', ' '))
    for needed in ('map_server', 'safety_filter', 'tello_bridge', 'demo', '$CONFIG/uav3d_sim.yaml',
                   'std_srvs/srv/Trigger', '--config', 'start'):
        assert needed in checked, f'no command shown checks {needed}'


def test_the_blocks_marked_runnable_run(tmp_path):
    ran = 0
    for page, code, marked in all_blocks('shell') + all_blocks('python'):
        if not marked:
            continue
        if code.lstrip().startswith(('import', 'from')):
            exec(compile(code, page, 'exec'), {})
        else:
            env = {'PATH': f'{ROOT / ".venv" / "bin"}:/usr/bin:/bin', 'HOME': str(tmp_path),
                   'PYTHONPATH': ':'.join(str(ROOT / 'src' / p) for p in ('lcbf_core', 'lcbf_ros', 'lcbf_tello'))}
            result = subprocess.run(['bash', '-euo', 'pipefail', '-c', code], cwd=ROOT, env=env, timeout=300,
                                    capture_output=True, text=True)
            assert result.returncode == 0, f'{page}: the block\n{code}\nexited {result.returncode}: {result.stderr}'
        ran += 1
    assert ran >= 3, ran


def test_the_yaml_shown_parses():
    shown = all_blocks('yaml')
    assert shown
    for page, code, _ in shown:
        assert isinstance(yaml.safe_load(code), dict), f'{page}: a YAML block does not parse to a mapping'


def test_the_python_shown_parses():
    for page, code, _ in all_blocks('python'):
        ast.parse(code, page)


def test_parameter_tables_match_the_declarations():
    spec = importlib.util.spec_from_file_location('param_tables', ROOT / 'scripts' / 'param_tables.py')
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    reference = PAGES['docs/parameters.md']
    for section in tables.SECTIONS:
        assert tables.table(section) in reference, f'docs/parameters.md: the table for {section} is out of date: ' \
                                                   f'run python scripts/param_tables.py docs/parameters.md'


def test_make_targets_named_exist():
    targets = make_targets()
    for page, text in PAGES.items():
        for target in set(re.findall(r'`make ([a-z-]+)', text)):
            assert target in targets, f'{page} names `make {target}`, the Makefile has none'


def test_links_between_pages_resolve():
    for page, text in PAGES.items():
        for link in re.findall(r'\]\(([^)#]+)(?:#[^)]*)?\)', text):
            if not link.startswith('http'):
                assert (ROOT / page).parent.joinpath(link).exists(), f'{page} links to {link}, which is not there'


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 250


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


def test_the_readme_example_prints_ok(capsys):
    code = next(code for lang, code, _ in blocks(README) if lang == 'python')
    exec(compile(code, 'README.md', 'exec'), {})
    assert capsys.readouterr().out.split()[0] == 'ok'


def test_the_adding_a_model_example_is_the_shipped_model():
    """The guide's worked example, run in models.py's namespace, behaves as models.velocity_setpoint."""
    import numpy as np

    from lcbf_core import models
    section = PAGES['docs/lcbf-sim.md'].split('## Adding a robot model', 1)[1]
    code = next(code for lang, code, _ in blocks(section) if lang == 'python')
    namespace = dict(vars(models), _REGISTRY={})
    exec(compile(code, 'docs/lcbf-sim.md', 'exec'), namespace)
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


FIGURE_EXEMPT = ('path', 'node', 'parameter', 'file', 'module', 'paper', 'what')


@pytest.mark.parametrize('page', sorted(PAGES))
def test_every_table_of_figures_names_the_command_that_produced_it(page):
    """A table of measured figures (not one of names: paths, nodes, parameters, files, modules) is preceded,
    within its section, by the command that produced it: a make target, or a script or benchmark by its path."""
    lines = PAGES[page].splitlines()
    for i, line in enumerate(lines):
        if not line.startswith('|') or lines[i - 1].startswith('|'):
            continue
        first = line.strip('|').split('|')[0].strip()
        if first in FIGURE_EXEMPT:
            continue
        start = max([j for j in range(i) if lines[j].startswith(('# ', '## '))], default=0)
        before = '\n'.join(lines[start:i])
        assert re.search(r'`make [a-z-]+`|`(python )?(bench|scripts|test)/[a-z_]+\.py', before), \
            f'{page} line {i + 1}: the table "{first} ..." names no command that produced it'
