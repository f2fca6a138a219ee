"""The certificates of b on disk and the start-up check (certificates.py): the key, the record, the verdicts
at start-up, the shipped file current for every shipped config, and lcbf-sim refusing a refuted b."""
import glob
import json
import os

import pytest

from lcbf_core import certificates, certify, cli
from lcbf_core.factory import model_and_clf
from lcbf_core.params import ConfigError, load_config, section_values

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config')
SHIPPED_CONFIGS = sorted(glob.glob(os.path.join(CONFIG, '*.yaml')))


def section(name='tello_hw', **changes):
    values = load_config(os.path.join(CONFIG, f'{name}.yaml'))['safety_filter']
    return section_values('safety_filter', dict(values, **changes), 'test')


@pytest.fixture
def user_file(tmp_path, monkeypatch):
    path = tmp_path / 'certificates.json'
    monkeypatch.setenv('LCBF_CERTIFICATES', str(path))
    return path


def test_the_key_changes_with_everything_the_verdict_depends_on():
    base = certificates.key(section())
    assert certificates.key(section()) == base
    changed = [section(b=1.9), section(lqr_q_diag=[2.0] * 6), section(lqr_r_diag=[1.0, 1.0, 2.0]),
               section(model_constants=[1.1, 0.8, 0.5, 0.3, 1.0])]
    assert len({base, *(certificates.key(s) for s in changed)}) == 5
    assert certificates.key(section(), beta=0.02) != base


def test_a_verdict_recorded_by_lcbf_check_is_found_at_start_up(user_file, tmp_path):
    config = tmp_path / 'tello.yaml'
    config.write_text(open(os.path.join(CONFIG, 'tello_hw.yaml')).read().replace('b: 2.0', 'b: 1.9'))
    s = load_config(str(config))['safety_filter']
    assert certificates.lookup(s) is None
    level, message = certificates.check_at_start(s, 'test')
    assert level == 'warning' and 'missing' in message and 'no counter-example' in message
    assert certificates.main(['--config', str(config)]) == 0
    entry = json.loads(user_file.read_text())[certificates.key(s)]
    assert entry['verdict'] == 'certified' and entry['b'] == 1.9 and entry['source'] == 'tello.yaml'
    level, message = certificates.check_at_start(s, 'test')
    assert level == 'info' and 'certified' in message


def test_a_refuted_b_is_refused_with_the_state_by_its_certificate_or_by_the_sampled_check(user_file):
    """uav3d_sim.yaml: Q = R = I, refuted at b 1.5 (test_certify.py) and at 1.4, whose certificate is not
    shipped; flown with uncertified_b: warn."""
    s = section('uav3d_sim', b=1.4, uncertified_b='refuse')
    with pytest.raises(ConfigError, match=r'sampled check .* thx'):
        certificates.check_at_start(s, 'test')              # no certificate: the sampled states refute it
    model, P, R = model_and_clf(s)
    cert = certify.certify(model, P, s['b'], R)
    assert cert.verdict == 'refuted'
    certificates.record(s, cert, model)
    with pytest.raises(ConfigError, match=r'refuted by its certificate.*thx .*lcbf-check'):
        certificates.check_at_start(s, 'test')
    level, message = certificates.check_at_start(section('uav3d_sim', b=1.4), 'test')
    assert level == 'error' and 'refuted by its certificate' in message and 'flying anyway' in message


def test_an_undecided_certificate_is_a_warning_after_the_sampled_check(user_file):
    s = section('velocity_sim')
    model, P, R = model_and_clf(s)
    certificates.record(s, certify.certify(model, P, s['b'], R, budget=5), model)
    level, message = certificates.check_at_start(s, 'test')
    assert level == 'warning' and 'undecided' in message


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=os.path.basename)
def test_every_shipped_config_has_its_certificate_in_the_shipped_file(path, user_file):
    """`make certificates` is rerun whenever a shipped config, a model or the bounds change."""
    entry = certificates.lookup(load_config(path)['safety_filter'])
    assert entry is not None, f'{path}: no certificate in {certificates.SHIPPED}: run make certificates'
    flown_anyway = load_config(path)['safety_filter']['uncertified_b'] == 'warn'
    assert entry['verdict'] in ('certified', 'undecided') or flown_anyway


def test_a_shipped_certificate_is_what_certify_finds_today(user_file):
    s = section('velocity_sim')
    model, P, R = model_and_clf(s)
    assert certify.certify(model, P, s['b'], R).verdict == certificates.lookup(s)['verdict'] == 'certified'


def test_lcbf_sim_refuses_a_refuted_b(tmp_path, user_file, capsys, refused_uav_config):
    assert cli.main(['--config', str(refused_uav_config), '--out', str(tmp_path / 'out')]) == 2
    assert 'refuted' in capsys.readouterr().err
    assert not (tmp_path / 'out' / 'summary.json').exists()
