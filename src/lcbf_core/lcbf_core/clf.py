"""Quadratic control Lyapunov functions V(x) = 0.5 x'Px, eq. (20), and the Schur complement M, eq. (26)."""
import numpy as np
import scipy.linalg


def check_spd(P, name='P') -> np.ndarray:
    """P as a float array, or ValueError if it is not a symmetric positive definite square matrix."""
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f'{name} must be a square matrix, got shape {P.shape}')
    if not np.all(np.isfinite(P)):
        raise ValueError(f'{name} must be finite, got {P}')
    scale = max(np.max(np.abs(P)), 1e-300)
    if np.max(np.abs(P - P.T)) > 1e-9 * scale:
        raise ValueError(f'{name} must be symmetric, got {P}')
    if np.linalg.eigvalsh(0.5 * (P + P.T))[0] <= 0.0:
        raise ValueError(f'{name} must be positive definite, got eigenvalues {np.linalg.eigvalsh(P)}')
    return 0.5 * (P + P.T)


def weight(W, size, name):
    """An LQR weight (size, size): identity for None or an empty list, a 1-D list is its diagonal."""
    if W is None or len(W) == 0:
        return np.eye(size)
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        if len(W) != size:
            raise ValueError(f'{name}: expected {size} numbers for this model, got {len(W)}')
        W = np.diag(W)
    if W.shape != (size, size):
        raise ValueError(f'{name} must be ({size}, {size}), got shape {W.shape}')
    return W


def lqr(model, Q=None, R=None) -> np.ndarray:
    """P of V(x) = 0.5 x'Px, eq. (20): the continuous Riccati solution at hover.

    Q (n, n) and R (m, m) default to identity (the paper gives none).
    Returns P (n, n), checked symmetric positive definite.
    """
    A, B = model.linearize()
    Q = weight(Q, model.n, 'Q')
    R = check_spd(weight(R, model.m, 'R'), 'R')
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return check_spd(P, 'P (Riccati solution)')


def lqr_gain(model, P, R=None) -> np.ndarray:
    """LQR feedback K = R^-1 B'P (m, n) at hover: u = u_eq - K (x - x_eq)."""
    _, B = model.linearize()
    R = weight(R, model.m, 'R')
    return np.linalg.solve(R, B.T @ P)


def lqr_law(model, K, x, q, u_eq=None) -> np.ndarray:
    """The LQR law toward hover at position q, u = u_eq - K (x - x_eq(q)), clipped to the input box (u_eq: the
    hover input, default the model's)."""
    u_eq = model.u_eq if u_eq is None else u_eq
    return np.clip(u_eq - K @ (x - model.equilibrium(q)), model.u_min, model.u_max)


def schur_complement(P, T) -> np.ndarray:
    """M (k, k), eq. (26): min over the non-translational state of V, as a quadratic in the translation.

    For x = T z + N w with N spanning the complement of col(T),
    min_w 0.5 x'Px = 0.5 z'Mz with M = T'PT - T'PN (N'PN)^-1 N'PT;
    for a selection T this is Paa - Pab Pbb^-1 Pab'.
    """
    P = check_spd(P)
    T = np.asarray(T, dtype=float)
    if T.ndim != 2 or T.shape[0] != P.shape[0] or np.linalg.matrix_rank(T) != T.shape[1]:
        raise ValueError(f'T must be ({P.shape[0]}, k) of full column rank, got shape {T.shape}')
    N = scipy.linalg.null_space(T.T)
    H = T.T @ P @ T
    if N.shape[1] == 0:
        return H
    C = T.T @ P @ N
    M = H - C @ np.linalg.solve(N.T @ P @ N, C.T)
    return 0.5 * (M + M.T)


def non_decreasing_states(model, P, b, samples=20000, seed=0) -> np.ndarray:
    """Sampled check of F(b) < 0, eq. (9): the states, of `samples` drawn uniformly from the ellipsoid
    V(x) <= b, where no input in the box makes V decrease (min over u of dV/dx (f + g u) > 0), (count, n).

    Each one refutes b; none is evidence for b, not the branch-and-bound proof the paper cites (certify.py).
    """
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(P)
    z = rng.normal(size=(samples, model.n))
    z *= (rng.uniform(size=(samples, 1)) ** (1 / model.n)) / np.linalg.norm(z, axis=1, keepdims=True)
    X = np.linalg.solve(L.T, np.sqrt(2 * b) * z.T).T          # 0.5 x'Px <= b
    bad = []
    for x in X:
        grad = P @ x
        lg = grad @ model.g(x)
        best = np.where(lg > 0, model.u_min, model.u_max)     # minimises the linear term
        bad.append(grad @ model.f(x) + lg @ best > 0)
    return X[np.array(bad, bool)]


def decrease_violations(model, P, b, samples=20000, seed=0) -> float:
    """The fraction of non_decreasing_states among `samples`: 0.0 is evidence for b, not the proof."""
    return len(non_decreasing_states(model, P, b, samples, seed)) / samples
