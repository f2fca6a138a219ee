"""sim_plant flies its mismatch and gust parameters: the plant is not the model the commands were made for."""
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from lcbf_ros.sim_plant import SimPlant


def hover_for_a_second(domain_id, **params):
    """The state of sim_plant (uav10, no command: the model's hover input) after 1 s of ticks."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = SimPlant(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    try:
        for _ in range(100):
            node.last_wall = time.monotonic() - 0.01           # one 10 ms tick of simulated time each
            node.tick()
        return node.x.copy()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('params', [{'mismatch': 0.2}, {'gust': 2.0}])
def test_a_plant_with_model_error_drifts_off_the_hover_that_holds_the_model(domain_id, params):
    at_rest = hover_for_a_second(domain_id)
    assert np.allclose(at_rest[[1, 5, 9]], 0.0, atol=1e-9)
    drifted = hover_for_a_second(domain_id, model_error_seed=3, **params)
    assert np.linalg.norm(drifted[[1, 5, 9]]) > 0.05
    again = hover_for_a_second(domain_id, model_error_seed=3, **params)      # seeded: the same draw
    assert np.allclose(drifted, again, atol=0.02)        # a tick integrates the wall time passed: 10 or 11 steps
