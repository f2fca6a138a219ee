"""Control-affine robot models x' = f(x) + g(x) u, eq. (1), with translational symmetry (2).

Every model gives the drift f(x) (n,), the input matrix g(x) (n, m), the
embedding T (n, k) of the translation (the position coordinates), the input
box [u_min, u_max] and the equilibrium (hover) input u_eq.  Constants are
keyword arguments whose defaults are the paper's values.

A model also carries, as plain functions, what the rest of the system needs to know of it: its
bang-bang nominal for the planner ((21), (25)) and its state <-> RigidBody mapping, which the ROS
adapters turn into nav_msgs/Odometry.  Adding a model is a factory here and a line in _REGISTRY.
"""
import inspect
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Tuple

import numpy as np

from . import interval


class RigidBody(NamedTuple):
    """What nav_msgs/Odometry says of a state, in ENU (REP-103): position (3,), velocity (3,) in the map
    frame, roll and pitch (rad), body rates (3,).  Yaw is no state of our models."""
    position: np.ndarray
    velocity: np.ndarray
    roll: float
    pitch: float
    angular: np.ndarray


@dataclass(frozen=True)
class Model:
    """A control-affine model with translational symmetry, eqs. (1)-(2).

    position_index: the k state indices of the position; T selects them.
    velocity_commands: the inputs are ENU velocity set-points in m/s, so the ROS nodes speak
    geometry_msgs/Twist (cmd_vel) for it instead of the model's input vector.
    bang_bang(axis, sign, rng): the planner's nominal input for a move along +-axis.
    body(x) -> RigidBody and state(RigidBody) -> x: the state's pose and motion, exact both ways.
    f_box(lo, hi) -> (lo, hi) and g_box(lo, hi) -> (lo, hi): sound enclosures of f(x) and g(x) over the state
    box [lo, hi] (interval arithmetic, interval.py), for reachable sets (reach.py) and the certificate of b
    (certify.py); optional: without them no collision can be proven unavoidable and no b certified.
    blocks: ((state indices, input indices), ...), subsystems whose drift and input rows depend only on their
    own states and inputs (the uav10's three axes, say); empty: one block, the whole model.
    linear_split: (A, remainder_box): A the exact Jacobian of f + g u_eq at hover and remainder_box(lo, hi, K) an
    enclosure over the box of r(x) = f(x) + g(x) (u_eq - K x) - (A - g(0) K) x, the closed loop of a linear law
    u = u_eq - K x less its linearisation (for a constant g, f(x) - f(0) - A x, K aside); it lets the
    certificate of b prove the LQR law's region at once (certify.py); optional.
    """

    name: str
    state_names: Tuple[str, ...]
    input_names: Tuple[str, ...]
    position_index: Tuple[int, ...]
    f: Callable[[np.ndarray], np.ndarray]
    g: Callable[[np.ndarray], np.ndarray]
    u_min: np.ndarray
    u_max: np.ndarray
    u_eq: np.ndarray
    bang_bang: Callable[[int, int, np.random.Generator], np.ndarray]
    body: Callable[[np.ndarray], RigidBody]
    state: Callable[[RigidBody], np.ndarray]
    params: dict = field(default_factory=dict)
    velocity_commands: bool = False
    f_box: Callable = None
    g_box: Callable = None
    blocks: Tuple = ()
    linear_split: Tuple = None

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    @property
    def k(self) -> int:
        return len(self.position_index)

    @property
    def T(self) -> np.ndarray:
        """Embedding matrix T (n, k) of eq. (2): T q puts q into the position slots."""
        T = np.zeros((self.n, self.k))
        T[list(self.position_index), range(self.k)] = 1.0
        return T

    def equilibrium(self, q) -> np.ndarray:
        """Equilibrium state (n,) at position q (k,): at rest, level."""
        x = np.zeros(self.n)
        x[list(self.position_index)] = q
        return x

    def dynamics(self, x, u) -> np.ndarray:
        """x' = f(x) + g(x) u, eq. (1)."""
        return self.f(x) + self.g(x) @ u

    def dynamics_box(self, lo, hi):
        """A box that holds f(x) + g(x) u for every x in [lo, hi] and u in [u_min, u_max]."""
        flo, fhi = self.f_box(lo, hi)
        glo, ghi = self.g_box(lo, hi)
        ulo, uhi = interval.matvec(glo, ghi, self.u_min, self.u_max)
        return flo + ulo, fhi + uhi

    def linearize(self, x=None, u=None, step=1e-6):
        """Jacobians (A, B) of eq. (1) at (x, u) (default: hover at the origin), central differences."""
        x = np.zeros(self.n) if x is None else np.asarray(x, float)
        u = self.u_eq if u is None else np.asarray(u, float)
        A = np.empty((self.n, self.n))
        for i in range(self.n):
            e = np.zeros(self.n)
            e[i] = step
            A[:, i] = (self.dynamics(x + e, u) - self.dynamics(x - e, u)) / (2 * step)
        return A, self.g(x).copy()


def planar_two_rotor(gravity=2.0, thrust_max=2.0) -> Model:
    """Planar two-rotor, eq. (19): x = [px, vx, py, vy, theta, omega], u = [f1, f2] in [0, thrust_max]."""

    def f(x):
        return np.array([x[1], 0.0, x[3], -gravity, x[5], 0.0])

    def g(x):
        s, c = np.sin(x[4]), np.cos(x[4])
        return np.array([[0.0, 0.0], [s, s], [0.0, 0.0], [c, c], [0.0, 0.0], [1.0, -1.0]])

    def f_box(lo, hi):
        return (np.array([lo[1], 0.0, lo[3], -gravity, lo[5], 0.0]),
                np.array([hi[1], 0.0, hi[3], -gravity, hi[5], 0.0]))

    def g_box(lo, hi):
        (slo, shi), (clo, chi) = interval.sin(lo[4], hi[4]), interval.cos(lo[4], hi[4])
        glo, ghi = np.zeros((6, 2)), np.zeros((6, 2))
        glo[1], ghi[1], glo[3], ghi[3] = slo, shi, clo, chi
        glo[5], ghi[5] = [1.0, -1.0], [1.0, -1.0]
        return glo, ghi

    A = np.zeros((6, 6))                   # d(f + g u_eq)/dx at hover: the thrust u_eq sum = gravity tilts with theta
    A[[0, 1, 2, 4], [1, 4, 3, 5]] = [1.0, gravity, 1.0, 1.0]

    def remainder_box(lo, hi, K):
        """Under u = u_eq + d, d = -K x, the thrust is gravity + S with S = d1 + d2, and f + g u less
        (A - g(0) K) x leaves gravity (sin th - th) + sin th S in vx' and (cos th - 1)(gravity + S) in vy'
        (sin th - th decreases)."""
        th_lo, th_hi = lo[4], hi[4]
        S_lo, S_hi = interval.linear(-(K[0] + K[1])[None, :], lo, hi)
        s_lo, s_hi = interval.sin(th_lo, th_hi)
        c_lo, c_hi = interval.cos(th_lo, th_hi)
        p_lo, p_hi = interval.times(s_lo, s_hi, S_lo[0], S_hi[0])
        q_lo, q_hi = interval.times(c_lo - 1.0, c_hi - 1.0, gravity + S_lo[0], gravity + S_hi[0])
        ends = gravity * (np.sin(th_hi) - th_hi), gravity * (np.sin(th_lo) - th_lo)       # either sign of gravity
        rlo, rhi = np.zeros(6), np.zeros(6)
        rlo[1], rhi[1] = min(ends) + p_lo, max(ends) + p_hi
        rlo[3], rhi[3] = q_lo, q_hi
        return rlo, rhi

    top = float(thrust_max)
    table = {(0, 1): [top, 0.0], (0, -1): [0.0, top], (1, 1): [top, top], (1, -1): [0.0, 0.0]}   # (21)

    def bang_bang(axis, sign, rng):
        return np.array(table[(axis, sign)])

    def body(x):
        """The vertical plane x-z: position (px, 0, py), pitch = theta, angular.y = omega."""
        px, vx, py, vy, theta, omega = x
        return RigidBody(np.array([px, 0.0, py]), np.array([vx, 0.0, vy]), 0.0, theta, np.array([0.0, omega, 0.0]))

    def state(b):
        p, v, w = b.position, b.velocity, b.angular
        return np.array([p[0], v[0], p[2], v[2], b.pitch, w[1]])

    return Model(
        name='planar_two_rotor',
        state_names=('px', 'vx', 'py', 'vy', 'theta', 'omega'),
        input_names=('f1', 'f2'),
        position_index=(0, 2),
        f=f, g=g,
        u_min=np.zeros(2), u_max=np.full(2, float(thrust_max)),
        u_eq=np.full(2, gravity / 2.0),
        bang_bang=bang_bang, body=body, state=state, f_box=f_box, g_box=g_box,
        linear_split=(A, remainder_box),
        params={'gravity': gravity, 'thrust_max': thrust_max},
    )


def uav10(k0=10.0, k1=8.0, n0=10.0, kT=0.91, gravity=9.81, tilt_max_deg=10.0) -> Model:
    """10-state near-hover quadrotor, eq. (24).

    x = [px, vx, thx, wx, py, vy, thy, wy, pz, vz] (m, m/s, rad, rad/s),
    u = [ux, uy, uz]: desired pitch and roll (rad, |.| <= tilt_max_deg) and
    vertical thrust uz in [0.5 g, 1.5 g]; hover uz = g / kT.
    """

    def f(x):
        _, vx, thx, wx, _, vy, thy, wy, _, vz = np.asarray(x).tolist()     # floats: RK4 calls this 4 times
        return np.array([
            vx, gravity * np.tan(thx), -k1 * thx + wx, -k0 * thx,   # (24a), (24b)
            vy, gravity * np.tan(thy), -k1 * thy + wy, -k0 * thy,   # (24c), (24d)
            vz, -gravity,                                            # (24e)
        ])

    g_matrix = np.zeros((10, 3))
    g_matrix[3, 0] = n0
    g_matrix[7, 1] = n0
    g_matrix[9, 2] = kT

    def g(x):
        return g_matrix

    linear_part = np.zeros((10, 10))            # f less its two tan terms, (24a)-(24e)
    linear_part[[0, 2, 2, 3, 4, 6, 6, 7, 8], [1, 2, 3, 2, 5, 6, 7, 6, 9]] = [1, -k1, 1, -k0, 1, -k1, 1, -k0, 1]

    def f_box(lo, hi):
        flo, fhi = interval.linear(linear_part, lo, hi)
        tlo, thi = interval.tan(lo[[2, 6]], hi[[2, 6]])
        flo[[1, 5]], fhi[[1, 5]] = gravity * tlo, gravity * thi
        flo[9] = fhi[9] = -gravity
        return flo, fhi

    def g_box(lo, hi):
        return g_matrix, g_matrix

    A = linear_part.copy()
    A[[1, 5], [2, 6]] = gravity

    def remainder_box(lo, hi, K):
        """f(x) - f(0) - A x (g is constant) = gravity (tan th - th) in the two velocity rows; tan th - th
        increases."""
        rlo, rhi = np.zeros(10), np.zeros(10)
        tlo, thi = interval.tan(lo[[2, 6]], hi[[2, 6]])
        rlo[[1, 5]], rhi[[1, 5]] = gravity * (tlo - lo[[2, 6]]), gravity * (thi - hi[[2, 6]])
        return rlo, rhi

    tilt = np.deg2rad(tilt_max_deg)
    thrust = (0.5 * gravity, gravity / kT, 1.5 * gravity)       # uz: min, hover, max

    def bang_bang(axis, sign, rng):
        delta = rng.uniform(-np.deg2rad(5), np.deg2rad(5), 2)
        u = np.array([delta[0], delta[1], thrust[1]])                                               # (25)
        if axis == 2:
            u[2] = thrust[2] if sign > 0 else thrust[0]
        else:
            u[axis] = sign * tilt
        return u

    def body(x):
        """thx tilts the thrust toward +x (pitch = thx), thy toward +y (roll = -thy); the rate states
        go in angular = (-wy, wx, 0)."""
        px, vx, thx, wx, py, vy, thy, wy, pz, vz = x
        return RigidBody(np.array([px, py, pz]), np.array([vx, vy, vz]), -thy, thx, np.array([-wy, wx, 0.0]))

    def state(b):
        p, v, w = b.position, b.velocity, b.angular
        return np.array([p[0], v[0], b.pitch, w[1], p[1], v[1], -b.roll, -w[0], p[2], v[2]])

    return Model(
        name='uav10',
        state_names=('px', 'vx', 'thx', 'wx', 'py', 'vy', 'thy', 'wy', 'pz', 'vz'),
        input_names=('ux', 'uy', 'uz'),
        position_index=(0, 4, 8),
        f=f, g=g,
        u_min=np.array([-tilt, -tilt, thrust[0]]),
        u_max=np.array([tilt, tilt, thrust[2]]),
        u_eq=np.array([0.0, 0.0, thrust[1]]),
        bang_bang=bang_bang, body=body, state=state, f_box=f_box, g_box=g_box,
        blocks=(((0, 1, 2, 3), (0,)), ((4, 5, 6, 7), (1,)), ((8, 9), (2,))),      # the axes of (24)
        linear_split=(A, remainder_box),
        params={'k0': k0, 'k1': k1, 'n0': n0, 'kT': kT, 'gravity': gravity,
                'tilt_max_deg': tilt_max_deg},
    )


def _velocity_tracking(name, gains, taus, u_max, params, velocity_commands=False) -> Model:
    """Per ENU axis p' = v, v' = (gain u - v) / tau: x = [px, vx, py, vy, pz, vz], u in [-u_max, u_max]."""
    gains, taus = np.asarray(gains, float), np.asarray(taus, float)

    def f(x):
        v = x[[1, 3, 5]]
        out = np.zeros(6)
        out[[0, 2, 4]] = v
        out[[1, 3, 5]] = -v / taus
        return out

    g_matrix = np.zeros((6, 3))
    g_matrix[[1, 3, 5], [0, 1, 2]] = gains / taus

    def g(x):
        return g_matrix

    drift = np.zeros((6, 6))
    drift[[0, 2, 4], [1, 3, 5]] = 1.0
    drift[[1, 3, 5], [1, 3, 5]] = -1.0 / taus

    def f_box(lo, hi):
        return interval.linear(drift, lo, hi)

    def g_box(lo, hi):
        return g_matrix, g_matrix

    u_max = np.asarray(u_max, float)

    def bang_bang(axis, sign, rng):
        u = np.zeros(3)                   # full stick (full speed) along the move, like (25) without the delta
        u[axis] = sign * u_max[axis]
        return u

    def body(x):
        """Position and velocity; level attitude (the odometry's yaw is no state)."""
        px, vx, py, vy, pz, vz = x
        return RigidBody(np.array([px, py, pz]), np.array([vx, vy, vz]), 0.0, 0.0, np.zeros(3))

    def state(b):
        p, v = b.position, b.velocity
        return np.array([p[0], v[0], p[1], v[1], p[2], v[2]])

    return Model(
        name=name,
        state_names=('px', 'vx', 'py', 'vy', 'pz', 'vz'),
        input_names=('ux', 'uy', 'uz'),
        position_index=(0, 2, 4),
        f=f, g=g,
        u_min=-u_max, u_max=u_max,
        u_eq=np.zeros(3),
        bang_bang=bang_bang, body=body, state=state, f_box=f_box, g_box=g_box,
        blocks=(((0, 1), (0,)), ((2, 3), (1,)), ((4, 5), (2,))),
        linear_split=(drift, lambda lo, hi, K: (np.zeros(6), np.zeros(6))),      # f is linear, g constant
        params=params,
        velocity_commands=velocity_commands,
    )


def velocity_setpoint(tau_xy=0.3, tau_z=0.3, speed_max_xy=2.0, speed_max_z=1.0) -> Model:
    """A robot under a velocity controller of its own (a PX4 or ArduPilot offboard mode, a ground robot's
    base, a Nav2 stack): per ENU axis p' = v, v' = (u - v) / tau, u the velocity set-point in m/s.

    x = [px, vx, py, vy, pz, vz] (m, m/s); u = [ux, uy, uz] (m/s) with |ux|, |uy| <= speed_max_xy and
    |uz| <= speed_max_z; hover u = 0.  Its commands are geometry_msgs/Twist(Stamped) (cmd_vel).
    """
    return _velocity_tracking('velocity_setpoint', np.ones(3), [tau_xy, tau_xy, tau_z],
                              [speed_max_xy, speed_max_xy, speed_max_z],
                              {'tau_xy': tau_xy, 'tau_z': tau_z, 'speed_max_xy': speed_max_xy,
                               'speed_max_z': speed_max_z}, velocity_commands=True)


def tello_translational(gain_xy=1.0, gain_z=0.8, tau_xy=0.5, tau_z=0.3, stick_max=1.0) -> Model:
    """Translational model of the Tello / Robomaster TT under its own autopilot (Table I(c)).

    The paper says only "simplified nonlinear dynamic model of the translational subsystem".
    The Tello's autopilot tracks rc sticks as velocity set-points, so this is velocity_setpoint with a
    stick gain: each ENU axis p' = v, v' = (gain u - v) / tau: x = [px, vx, py, vy, pz, vz] (m, m/s),
    u = stick fractions [ux, uy, uz] in [-stick_max, stick_max] along east, north, up; hover u = 0.
    gain (m/s at full stick) and tau (s) are to be fitted to the drone (scripts/fit_tello.py).
    """
    return _velocity_tracking('tello_translational', [gain_xy, gain_xy, gain_z], [tau_xy, tau_xy, tau_z],
                              np.full(3, float(stick_max)),
                              {'gain_xy': gain_xy, 'gain_z': gain_z, 'tau_xy': tau_xy, 'tau_z': tau_z,
                               'stick_max': stick_max})


_REGISTRY = {'planar_two_rotor': planar_two_rotor, 'uav10': uav10, 'tello_translational': tello_translational,
             'velocity_setpoint': velocity_setpoint}


def get(name: str, **params) -> Model:
    """The model called `name` (one of names()), constants overridable by keyword."""
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f'unknown model {name!r}; known: {sorted(_REGISTRY)}') from None
    return factory(**params)


def names():
    return sorted(_REGISTRY)


def constant_names(name):
    """The constants of model `name`, in the order `from_constants` takes them."""
    return tuple(inspect.signature(_REGISTRY[name]).parameters)


def constants(name, values=()):
    """{constant: value} of model `name`, every one of them: its defaults with the first len(values) (in
    constant_names order) replaced."""
    defaults = {key: p.default for key, p in inspect.signature(_REGISTRY[name]).parameters.items()}
    if len(values) > len(defaults):
        raise ValueError(f'model_constants: {name} has {len(defaults)} constants {list(defaults)}, got {len(values)}')
    return dict(defaults, **dict(zip(defaults, values)))


def from_constants(name, values=()):
    """Model `name` with its first len(values) constants (in constant_names order) replaced."""
    if name not in _REGISTRY:
        return get(name)                    # the error naming the known models
    return get(name, **constants(name, values))
