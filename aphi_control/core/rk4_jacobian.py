"""RK4's successor and its Jacobians by the chain rule through the four stages (docs/STEP_TIME.md).

For x_next = phi(x, u) of :func:`aphi_control.core.dynamics.rk4_step` the linearisation needs
A = d x_next / dx (nx, nx) and B = d x_next / du (nx, nu).  CasADi's ``jacobian`` of the expanded
RK4 expression differentiates the whole graph (forward mode with coloured seeds); here the model's
own sparse Jacobians F_x, F_u at the four stage points are propagated instead, with
S = d x_k / d[x; u] (nx, nx + nu), starting from S = [I 0]:

    dk_1 = F(x_k) S,  dk_2 = F(x_k + h/2 k_1) (S + h/2 dk_1),  dk_3 = F(...) (S + h/2 dk_2),
    dk_4 = F(x_k + h k_3) (S + h dk_3),   S <- S + h/6 (dk_1 + 2 dk_2 + 2 dk_3 + dk_4)

with F(z) [dz/d(x,u)] = F_x(z) dz/d(x,u) + F_u(z) [0 I].  The same derivative (equal to
round-off, 4e-16 on the models here), in about two thirds of the instructions (the predictive
admittance's xn, A, B: 11.8k against 17.6k; the hybrid with every issue-13 option: 15.1k against
23.7k).  Used only for the extensions' models
(:attr:`OcpDefinition.is_extension <aphi_control.core.ocp.OcpDefinition.is_extension>`): the thesis's three
models keep CasADi's derivative, so their generated code stays byte for byte (the tests of
test_friction_model.py / test_disturbance_observer.py hash it).
"""
from __future__ import annotations

import casadi as ca


def step_and_jacobians(f: ca.Function, x: ca.SX, u: ca.SX, p, dt: float, substeps: int = 1):
    """(x_next (nx,), A (nx, nx), B (nx, nu)) of RK4 over ``dt`` in ``substeps`` steps with u held,
    for the model ``f(x, u, p) -> (x_dot, ...)`` (only its first output is integrated); x, u, p SX."""
    nx, nu = x.numel(), u.numel()
    p = ca.vertcat(*p) if isinstance(p, (list, tuple)) else p
    xs, us, ps = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", p.numel())
    xdot = f(xs, us, ps)[0]
    jac = ca.Function("rk4_jac", [xs, us, ps], [xdot, ca.jacobian(xdot, xs), ca.jacobian(xdot, us)])
    E = ca.horzcat(ca.SX(nu, nx), ca.SX.eye(nu))  # d u / d[x; u]
    S = ca.horzcat(ca.SX.eye(nx), ca.SX(nx, nu))  # d x_k / d[x; u]
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        ks, dks = [], []
        z, dz = xk, S
        for c in (0.5, 0.5, 1.0, None):
            k, Fx, Fu = jac(z, u, p)
            dk = ca.mtimes(Fx, dz) + ca.mtimes(Fu, E)
            ks.append(k)
            dks.append(dk)
            if c is not None:
                z, dz = xk + c * h * k, S + c * h * dk
        xk = xk + (h / 6.0) * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        S = S + (h / 6.0) * (dks[0] + 2 * dks[1] + 2 * dks[2] + dks[3])
    return xk, S[:, :nx], S[:, nx:]
