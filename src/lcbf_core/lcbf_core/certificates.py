"""Certificates of b (certify.py) kept on disk, lcbf-check, and the start-up check of the filter node and lcbf-sim.

The certificate is computed once, offline (lcbf-check); a start-up only looks it up.  Its key is everything
the verdict depends on: the model's name and every one of its constants (they set f, g and the input box),
the LQR weights Q and R (P is their Riccati solution, eq. (20): keying the user's numbers, not P's last
bits, gives the same key on every machine), b, beta, and VERSION, raised whenever certify.py's bounds or a
model's equations change.  Two files are read: the one shipped beside this module (`make certificates`
writes it for the shipped configs) and the user's (LCBF_CERTIFICATES, default
~/.cache/lcbf/certificates.json), where lcbf-check records every verdict it reaches.
"""
import argparse
import hashlib
import json
import os
import sys

from . import certify, clf, models
from .certify import BETA
from .factory import clf_weights, model_and_clf, model_from
from .params import ConfigError, load_config

VERSION = 3
SHIPPED = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'certificates.json')
SAMPLES = 5000          # the sampled check's states on a cache miss (~0.1 s)


def user_cache():
    """The user's certificate file: LCBF_CERTIFICATES, or certificates.json in ~/.cache/lcbf."""
    cache_home = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.environ.get('LCBF_CERTIFICATES') or os.path.join(cache_home, 'lcbf', 'certificates.json')


def key(section, beta=BETA):
    """The certificate's key for a safety_filter section (params.load_config's values)."""
    model = model_from(section)
    Q, R = clf_weights(model, section)
    text = json.dumps({'version': VERSION, 'model': section['model'],
                       'constants': models.constants(section['model'], section['model_constants']),
                       'Q': Q.tolist(), 'R': R.tolist(), 'b': float(section['b']), 'beta': float(beta)},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _read(path):
    try:
        with open(path) as fh:
            return json.load(fh)
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as e:
        raise ConfigError(f'{path}: cannot read the certificates: {e}') from None


def lookup(section, beta=BETA):
    """The recorded certificate of the section's b ({'verdict', 'b', 'beta', 'boxes', 'seconds', ...}), the
    user's file first, or None."""
    k = key(section, beta)
    return _read(user_cache()).get(k) or _read(SHIPPED).get(k)


def record(section, cert, model, path=None, source=''):
    """Write certify.Certificate `cert` of the section's b into `path` (default: the user's file)."""
    path = path or user_cache()
    entries = _read(path)
    entries[key(section, cert.beta)] = {
        'model': model.name, 'b': cert.b, 'beta': cert.beta, 'verdict': cert.verdict, 'boxes': cert.boxes,
        'seconds': round(cert.seconds, 2), 'source': source,
        'counterexample': None if cert.counterexample is None else cert.counterexample.tolist(),
        'decrease': cert.decrease}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path + '.tmp', 'w') as fh:
        json.dump(entries, fh, indent=1, sort_keys=True)
    os.replace(path + '.tmp', path)


def check_at_start(section, where):
    """The start-up check of the section's b: (level, message) to log, level 'info' (certified), 'warning' (no
    certificate, or an undecided one, and no counter-example in the sampled check) or 'error' (refuted, flown
    because uncertified_b is 'warn'); ConfigError when b is refuted and uncertified_b is 'refuse'.  Refuted:
    by its certificate or, without one, by a state of the sampled check (clf.non_decreasing_states)."""
    b, names = section['b'], model_from(section).state_names
    entry = lookup(section)
    if entry and entry['verdict'] == 'certified':
        return 'info', (f"b = {b:g} certified (eq. (9), dV/dt <= -{entry['beta']:g} V, {entry['boxes']} boxes "
                        f"in {entry['seconds']:g} s, recorded certificate)")
    if entry and entry['verdict'] == 'refuted':
        state = certify.state_text(names, entry['counterexample'])
        refuted = f'b = {b:g} is refuted by its certificate of eq. (9): at [{state}] no input in the box decreases V'
    else:
        model, P, _ = model_and_clf(section)
        bad = clf.non_decreasing_states(model, P, b, SAMPLES)
        if not len(bad):
            undecided = ' (the certificate was undecided at its box budget)' if entry else ''
            return 'warning', (f'b = {b:g} not certified{undecided}: the certificate of eq. (9) is missing for '
                               'this model, its constants, Q, R and b (lcbf-check --config FILE records one); the '
                               f'sampled check found no counter-example in {SAMPLES} states: evidence, not the proof')
        refuted = (f'b = {b:g} is refuted by the sampled check of eq. (9) ({len(bad)} of {SAMPLES} states with no '
                   f'input in the box that decreases V, e.g. [{certify.state_text(names, bad[0])}])')
    if section['uncertified_b'] == 'warn':
        return 'error', f'{refuted}; flying anyway (uncertified_b: warn): h >= 0 is not guaranteed there'
    raise ConfigError(f'{where}: {refuted}; lower b or retune lqr_q_diag / lqr_r_diag (lcbf-check --config FILE '
                      '--largest), or set uncertified_b: warn to fly it anyway')


EXIT = {'certified': 0, 'refuted': 1, 'undecided': 2}
BAD_CONFIG = 3


def main(argv=None):
    """lcbf-check: certify the safety_filter section's b, eq. (9), for each parameter file."""
    parser = argparse.ArgumentParser(prog='lcbf-check', description=main.__doc__.split(': ', 1)[1])
    parser.add_argument('--config', nargs='+', required=True, help='ROS 2 parameter file(s)')
    parser.add_argument('--beta', type=float, default=BETA,
                        help='the decrease asked for, dV/dt <= -beta V (1/s)')
    parser.add_argument('--budget', type=int, default=certify.MAX_BOXES, help='boxes per block before "undecided"')
    parser.add_argument('--largest', action='store_true', help='also the largest certified b up to the given one')
    parser.add_argument('--cache', help='the certificate file every verdict is recorded in, for the start-up '
                                        'check of safety_filter and lcbf-sim (default: $LCBF_CERTIFICATES, or '
                                        '~/.cache/lcbf/certificates.json)')
    args = parser.parse_args(argv)
    if not (0 <= args.beta < float('inf')) or args.budget < 1:
        parser.error(f'--beta must be finite and non-negative and --budget at least 1, got {args.beta} and '
                     f'{args.budget}')
    code, done = 0, {}          # configs of one key (the uav3d_* files) are certified once
    for path in args.config:
        try:
            section = load_config(path)['safety_filter']
            model, P, R = model_and_clf(section)
        except (ConfigError, ValueError) as e:
            print(f'lcbf-check: error: {e}', file=sys.stderr)
            return BAD_CONFIG
        k = key(section, args.beta)
        cert = done[k] = done.get(k) or certify.certify(model, P, section['b'], R, args.beta, budget=args.budget)
        print(f'{path}: safety_filter: {certify.describe(model, cert)}')
        try:
            record(section, cert, model, args.cache, source=os.path.basename(path))
        except (OSError, ConfigError) as e:
            print(f'lcbf-check: warning: the verdict is not recorded: {e}', file=sys.stderr)
        if args.largest and cert.verdict != 'certified':
            b, best = certify.largest_b(model, P, section['b'], R, args.beta, budget=args.budget)
            print(f'  largest certified b: {b:g}' + (f' ({best.seconds:.1f} s)' if best else ''))
        code = max(code, EXIT[cert.verdict])
    return code


if __name__ == '__main__':
    sys.exit(main())
