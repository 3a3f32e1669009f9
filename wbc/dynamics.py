"""Contact-consistent dynamics (the paper's equations (4)-(18)), in this project's sign.

With f the environment's wrench on the robot (f = -f_paper) and Γ = Sᵀτ:

    A q̈ + b + g = Γ + Jcᵀ f,        Jc q̈ + J̇c v = 0
    Λc = (Jc A⁻¹ Jcᵀ)⁻¹               (5)     J̄cᵀ = Λc Jc A⁻¹        (8)
    μc = Λc (Jc A⁻¹ b - J̇c v)        (6)     pc = Λc Jc A⁻¹ g       (7)
    f  = -J̄cᵀ Γ + μc + pc             (9)
    Pc = Jcᵀ J̄cᵀ,  hc = -Jcᵀ(μc+pc)  (11), (12)
    A q̈ + b + g + hc = (I - Pc) Γ      (10)

and for a task x with Jacobian J and drift J̇v:

    Λ = [J A⁻¹ (I - Pc) Jᵀ]⁻¹          (15)   J̄ᵀ = Λ J A⁻¹ (I - Pc)   (16)
    μ = J̄ᵀ b - Λ J̇ v + Λ J A⁻¹ Jcᵀ Λc J̇c v   (17)   p = J̄ᵀ g        (18)

Everything is computed from a Cholesky factorisation of A and of Λc⁻¹; no explicit
inverse of A is formed. A near-singular A (links of zero inertia and no armature: iCub, romeo)
is factorised with a rotor-inertia floor on its joint diagonal (``wbc.linalg.inertia_chol``;
``ContactDynamics.inertia_floor`` says which δ), the same in the controller and in the model world.
``Phi = A⁻¹ (I - Pc)`` is symmetric positive semi-definite: the
constrained inverse inertia.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import Contact, split, stack_terms
from .errors import ConfigError
from .linalg import TASK_LAMBDA_RCOND, chol_solve, inertia_chol, spd_inverse_solve


@dataclass
class ContactDynamics:
    """The contact space terms (5)-(12) at one state. Shapes: m stacked constraint rows."""

    contacts: list
    Jc: np.ndarray  # (m, nv)
    dJc: np.ndarray  # (m,) J̇c v (minus any stabilisation acceleration)
    A_chol: tuple  # Cholesky factor of A
    AinvJcT: np.ndarray  # (nv, m) A⁻¹ Jcᵀ
    Lambda_c: np.ndarray  # (m, m) (5)
    JcbarT: np.ndarray  # (m, nv) J̄cᵀ = Λc Jc A⁻¹ (8)
    mu_c: np.ndarray  # (m,) (6)
    p_c: np.ndarray  # (m,) (7)
    Pc: np.ndarray  # (nv, nv) (11)
    h_c: np.ndarray  # (nv,) (12)
    Phi: np.ndarray  # (nv, nv) A⁻¹ (I - Pc), symmetric
    qdd_0: np.ndarray  # (nv,) q̈ at Γ = 0: -Phi (b + g) - A⁻¹ Jcᵀ Λc J̇c v
    inertia_floor: float = 0.0  # δ [kg·m²] added to A's joint diagonal (a near-singular A), else 0

    @property
    def m(self) -> int:
        return self.Jc.shape[0]

    def wrenches(self, Gamma: np.ndarray) -> np.ndarray:
        """Stacked contact wrenches (9) for generalised force Γ (nv,)."""
        return -self.JcbarT @ Gamma + self.mu_c + self.p_c

    def qdd(self, Gamma: np.ndarray) -> np.ndarray:
        """q̈ from (10) for generalised force Γ (nv,)."""
        return self.Phi @ Gamma + self.qdd_0


def contact_dynamics(robot, contacts: list[Contact]) -> ContactDynamics:
    """Λc, J̄c, μc, pc, Pc, hc (5)-(12) at the robot's current state (after ``robot.update``)."""
    A, b, g = robot.A, robot.b, robot.g
    nv = robot.nv
    Ac, floor = inertia_chol(A, robot.n_base)  # A, or A + δ I on the joints if near-singular
    Ainv_bg = chol_solve(Ac, np.column_stack([b, g]))
    Jc, dJc = stack_terms(robot, contacts)
    m = Jc.shape[0]
    if m == 0:
        Ainv = chol_solve(Ac, np.eye(nv))
        z = np.zeros(0)
        return ContactDynamics(
            list(contacts), Jc, dJc, Ac, np.zeros((nv, 0)), np.zeros((0, 0)), np.zeros((0, nv)),
            z, z, np.zeros((nv, nv)), np.zeros(nv), Ainv, -(Ainv_bg[:, 0] + Ainv_bg[:, 1]), floor,
        )
    AinvJcT = chol_solve(Ac, Jc.T)  # (nv, m)
    Lc_inv = Jc @ AinvJcT
    Lc_inv = 0.5 * (Lc_inv + Lc_inv.T)
    JcbarT, Lambda_c = spd_inverse_solve(Lc_inv, AinvJcT.T)  # Λc Jc A⁻¹ = J̄cᵀ
    mu_c = JcbarT @ b - Lambda_c @ dJc
    p_c = JcbarT @ g
    Pc = Jc.T @ JcbarT
    h_c = -Jc.T @ (mu_c + p_c)
    Ainv = chol_solve(Ac, np.eye(nv))
    Phi = Ainv - AinvJcT @ JcbarT
    Phi = 0.5 * (Phi + Phi.T)
    qdd_0 = -Phi @ (b + g) - AinvJcT @ (Lambda_c @ dJc)
    return ContactDynamics(list(contacts), Jc, dJc, Ac, AinvJcT, Lambda_c, JcbarT, mu_c, p_c, Pc, h_c, Phi, qdd_0,
                           floor)


@dataclass
class TaskDynamics:
    """Operational-space terms (15)-(18) of a task with Jacobian J."""

    Lambda: np.ndarray  # (nx, nx)
    JbarT: np.ndarray  # (nx, nv)
    mu: np.ndarray  # (nx,)
    p: np.ndarray  # (nx,)


def task_dynamics(
    cd: ContactDynamics, robot, J: np.ndarray, dJ: np.ndarray, rcond: float = TASK_LAMBDA_RCOND
) -> TaskDynamics:
    """Λ, J̄ᵀ, μ, p (15)-(18) of a task (J (nx, nv), J̇v (nx,)) under the contacts ``cd``.

    Λ is the pseudo-inverse of J Φ Jᵀ where the task is singular under the contacts
    (directions with J Φ Jᵀ below ``rcond`` times the task's contact-free J A⁻¹ Jᵀ are dropped;
    a task wholly blocked by the contacts gets Λ = 0).
    """
    J = np.atleast_2d(J)
    if J.shape[1] != robot.nv:
        raise ConfigError(f"task Jacobian must have {robot.nv} columns, got {J.shape}")
    JPhi = J @ cd.Phi  # J A⁻¹ (I - Pc)
    Linv = JPhi @ J.T
    Linv = 0.5 * (Linv + Linv.T)
    # the task's inverse inertia without contacts, J A⁻¹ Jᵀ = J Φ Jᵀ + (J A⁻¹ Jcᵀ) Λc (J A⁻¹ Jcᵀ)ᵀ:
    # the scale against which a direction blocked by the contacts is singular
    free = np.diag(Linv)
    if cd.m:
        JAJc = J @ cd.AinvJcT
        free = free + np.einsum("ij,jk,ik->i", JAJc, cd.Lambda_c, JAJc)
    JbarT, Lam = spd_inverse_solve(Linv, JPhi, rcond, scale=float(free.max()))
    mu = JbarT @ robot.b - Lam @ dJ
    if cd.m:
        mu = mu + Lam @ (J @ (cd.AinvJcT @ (cd.Lambda_c @ cd.dJc)))
    p = JbarT @ robot.g
    return TaskDynamics(Lam, JbarT, mu, p)


def constrained_dynamics(robot, contacts: list[Contact], q, v, tau) -> tuple[np.ndarray, list[np.ndarray]]:
    """q̈ from (10) and each contact's wrench from (9) for actuated torques ``tau`` (na,).

    Updates ``robot`` at (q, v). Wrenches are the environment's on the robot, in each
    contact frame's axes, one array per contact.
    """
    robot.update(q, v)
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (robot.na,):
        raise ConfigError(f"tau must have shape ({robot.na},), got {tau.shape}")
    if not np.all(np.isfinite(tau)):
        raise ConfigError("tau is not finite")
    cd = contact_dynamics(robot, contacts)
    Gamma = robot.S.T @ tau
    return cd.qdd(Gamma), split(contacts, cd.wrenches(Gamma))
