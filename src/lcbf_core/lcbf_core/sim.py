"""Simulation of the full nonlinear model: fixed-step RK4 and collision checks."""
import numpy as np


def rk4_step(model, x, u, dt):
    """One classical Runge-Kutta step of x' = f(x) + g(x) u, eq. (1), with u held over dt."""
    k1 = model.dynamics(x, u)
    k2 = model.dynamics(x + 0.5 * dt * k1, u)
    k3 = model.dynamics(x + 0.5 * dt * k2, u)
    k4 = model.dynamics(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
