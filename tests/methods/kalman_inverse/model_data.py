"""Data of the stochastic driver model written out independently of the package's driver:
u_k ~ N(K_k e_k, (I - K_k J_k) Q) with K_k = Q J_k' (J_k Q J_k' + R)^-1 (P4-6d, P4-8), and
slack v_k ~ N(0, R) drawn independently, so that (P4-11) is the exact likelihood."""

import numpy as np


def model_data(Q, R, T, seed, J_scale=(0.5, 0.5, 1.0, 0.3), e_scale=3.0, J=None):
    rng = np.random.default_rng(seed)
    n_y, n_u = R.shape[0], Q.shape[0]
    if J is None:
        J = rng.normal(size=(T, n_y, n_u)) * np.asarray(J_scale)[:, None]
    e = rng.normal(size=(T, n_y)) * e_scale
    u = np.empty((T, n_u))
    for k in range(T):
        gamma = J[k] @ Q @ J[k].T + R
        K = Q @ J[k].T @ np.linalg.inv(gamma)
        sigma = Q - K @ J[k] @ Q
        u[k] = K @ e[k] + rng.multivariate_normal(np.zeros(n_u), 0.5 * (sigma + sigma.T))
    v = rng.multivariate_normal(np.zeros(n_y), R, size=T)
    w = e - np.einsum("kab,kb->ka", J, u)
    return u, v, w, e, J
