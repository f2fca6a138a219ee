"""Ground station and vehicle on two hosts joined by a lossy link (lossy_link.py: network namespaces, a link
in user space): map_server and planner on the ground, safety_filter and sim_plant on the vehicle, as
installed nodes, DDS over UDP only.  The small 3D map's flight over a clean link and over 10% loss with
30 +/- 10 ms each way; then over the lossy link with the link down for 5 s mid-flight."""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from lcbf_ros.lossy_link import LossyLink, available
from lcbf_ros.processes import start_nodes, stop_nodes

GROUND = (('lcbf_ros', 'map_server'), ('lcbf_ros', 'planner'))
VEHICLE = (('lcbf_ros', 'sim_plant'), ('lcbf_ros', 'safety_filter'))
GOAL = (8.5, 8.5, 8.5)
PROBE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'lossy_probe.py')
GROUND_WINDOW = 12.0     # s: the ground probe's record, about the flight

pytestmark = pytest.mark.skipif(not available(), reason='needs root, iproute2 and /dev/net/tun')


def fly(link, config, env, log_dir, timeout=60.0, outage=None):
    """One flight across `link`: the vehicle probe's record (lossy_probe.py), and the ground probe's under
    'ground' (GROUND_WINDOW s from the start).  outage: (after s, for s) the link is down."""
    env = dict(env, FASTDDS_BUILTIN_TRANSPORTS='UDPv4')       # no shared memory between the hosts
    os.makedirs(log_dir, exist_ok=True)
    procs = {**start_nodes(GROUND, str(config), log_dir, env, prefix=link.enter('ground')),
             **start_nodes(VEHICLE, str(config), log_dir, env, prefix=link.enter('vehicle'))}
    try:
        probes = [subprocess.Popen(link.enter(side) + [sys.executable, PROBE, *args], env=env,
                                   stdout=subprocess.PIPE, text=True)
                  for side, args in (('vehicle', [str(timeout), *map(str, GOAL)]),
                                     ('ground', [str(GROUND_WINDOW)]))]
        if outage is not None:
            time.sleep(outage[0])
            link.down = True
            time.sleep(outage[1])
            link.down = False
        vehicle, ground = (json.loads(p.communicate(timeout=timeout + 30)[0].strip().splitlines()[-1])
                           for p in probes)
        assert all(p.poll() is None for p in procs.values()), 'a node died'
    finally:
        stop_nodes(procs)
    return dict(vehicle, ground=ground)


def across(record):
    """{stream: (Hz, stamp age p50, p99 in ms)} of what crossed the link: /odom at the ground, /cmd/nominal at
    the vehicle, each through a best-effort reader (ours) and a reliable one."""
    out = {}
    for topic, side in (('/odom', record['ground']), ('/cmd/nominal', record)):
        for qos in ('best_effort', 'reliable'):
            got = np.array(side['arrivals'][f'{topic} {qos}']).reshape(-1, 2)
            span = got[-1, 0] - got[0, 0] if len(got) > 1 else np.inf
            out[f'{topic} {qos}'] = (len(got) / span, *np.percentile(1e3 * got[:, 1], [50, 99])) if len(got) else \
                (0.0, np.nan, np.nan)
    return out


def intervals(record):
    """/cmd/safe intervals (ms) at the vehicle from the first command after the goal's send."""
    t = np.array(record['cmd_times'])
    return np.diff(t[t >= record['t0']]) * 1e3


def test_a_flight_over_a_lossy_link_keeps_the_command_rate_and_arrives(small_config, node_env, tmp_path):
    with LossyLink(delay=0.0, jitter=0.0, loss=0.0) as link:
        clean = fly(link, small_config, node_env, str(tmp_path / 'clean'))
    with LossyLink(delay=0.03, jitter=0.01, loss=0.1) as link:
        lossy = fly(link, small_config, node_env, str(tmp_path / 'lossy'))
        loss = link.dropped / max(link.sent, 1)
    gaps = intervals(lossy)
    print(f"clean: {clean['time_s']:.1f} s; lossy ({100 * loss:.0f}% dropped): {lossy['time_s']:.1f} s, cmd/safe "
          f"{1e3 / gaps.mean():.1f} Hz, p99 interval {np.percentile(gaps, 99):.1f} ms, largest {gaps.max():.1f} ms, "
          f"{len(lossy['stale_reports'])} 'nominal stale' reports")
    for stream, (hz, p50, p99) in across(lossy).items():
        print(f'  across the lossy link, {stream}: {hz:.1f} Hz, stamp age p50 {p50:.1f} ms, p99 {p99:.1f} ms')
    for record in (clean, lossy):
        assert record['reached'] and not record['collided']
    # Sanity bounds for a loaded machine (make test with two CPU hogs: 71 Hz, p99 83 ms seen; a slow hour of this
    # host: 58 Hz); the idle figures, 100 Hz and a p99 of 14-15 ms, are in docs/reliability.md.
    assert 40 <= 1e3 / gaps.mean() <= 105 and np.percentile(gaps, 99) <= 150.0
    assert lossy['time_s'] <= 1.5 * clean['time_s']


def test_the_link_down_for_5_s_the_vehicle_hovers_and_then_flies_on(small_config, node_env, tmp_path):
    with LossyLink(delay=0.03, jitter=0.01, loss=0.1) as link:
        record = fly(link, small_config, node_env, str(tmp_path / 'outage'), timeout=90.0, outage=(8.0, 5.0))
    t0 = record['t0']
    stale = [t - t0 for t in record['stale_reports']]
    during = np.array(record['cmd_times']) - t0
    during = during[(during >= 8.0) & (during <= 13.0)]
    print(f"arrived {record['reached']} in {record['time_s']} s; 'nominal stale' reports at "
          f"{np.round(stale, 1).tolist()} s; cmd/safe during the outage {len(during) / 5.0:.0f} Hz, largest "
          f"interval {1e3 * np.diff(during).max():.0f} ms")
    assert record['reached'] and not record['collided']
    assert any(8.5 <= t <= 13.5 for t in stale), 'the vehicle did not say the nominal went stale'
    assert len(during) >= 250           # the vehicle's own loop kept sending (sanity bound: half its rate)
