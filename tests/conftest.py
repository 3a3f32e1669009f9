"""Shared fixtures: robots, seeded random states, contact sets, numerical helpers.

Every test that is not specific to one robot runs for Talos and G1 through the
module-scoped ``robot`` fixture. Random states follow one recipe (``random_state``):
``pin.randomConfiguration`` within the joint limits, with the free-flyer translation
drawn in a small box, v ~ N(0, 1) and τ ~ N(0, 10), all seeded.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import wbc

wbc.set_thread_limits()  # as the wbc command and the runner's workers do: one BLAS and OpenMP thread

ROBOTS = ("talos", "g1")
BASE_BOX = 0.5  # [m] half-size of the box the free-flyer translation is drawn in
TAU_STD = 10.0  # [N·m] standard deviation of random torques


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> wbc.RobotModel:
    """Each robot in turn (fresh per test module: tests update its state freely)."""
    return wbc.load_robot(request.param)


@pytest.fixture(scope="module")
def talos() -> wbc.RobotModel:
    return wbc.load_robot("talos")


def _random_q(robot: wbc.RobotModel, seed: int) -> np.ndarray:
    m = robot.model
    lo = m.lowerPositionLimit.copy()
    hi = m.upperPositionLimit.copy()
    if robot.floating:
        lo[:3], hi[:3] = -BASE_BOX, BASE_BOX
    pin.seed(1 + int(seed))  # glibc's srand: seeds 0 and 1 give the same sequence
    return pin.randomConfiguration(m, lo, hi)


def _random_state(robot: wbc.RobotModel, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, v, tau) at seed ``seed``: q within the limits, v ~ N(0, 1), tau ~ N(0, 10)."""
    rng = np.random.default_rng(10_000 + int(seed))
    q = _random_q(robot, seed)
    v = rng.standard_normal(robot.nv)
    tau = TAU_STD * rng.standard_normal(robot.na)
    return q, v, tau


@pytest.fixture(scope="session")
def random_state():
    """``random_state(robot, seed) -> (q, v, tau)``, reproducible."""
    return _random_state


@pytest.fixture(scope="session")
def random_q():
    """``random_q(robot, seed) -> q`` within the joint limits (base in a small box)."""
    return _random_q


def _contact_sets(robot: wbc.RobotModel) -> dict[str, list[wbc.Contact]]:
    lx, ly = robot.sole_size
    left, right = robot.foot("left"), robot.foot("right")
    return {
        "two_planes": [wbc.PlaneContact(left, lx, ly), wbc.PlaneContact(right, lx, ly)],
        "one_plane": [wbc.PlaneContact(left, lx, ly)],
        "line": [wbc.LineContact(left, ly)],
        "plane_and_hand_point": [wbc.PlaneContact(right, lx, ly), wbc.PointContact(robot.hand("left"))],
    }


@pytest.fixture(scope="session")
def contact_sets():
    """``contact_sets(robot) -> {name: [contacts]}``: both soles, one sole, a sole as a line,
    a sole plus a point contact on a hand."""
    return _contact_sets


def _rel_err(a, b) -> float:
    """‖a − b‖ / ‖b‖ (‖b‖ floored at 1e-12)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


@pytest.fixture(scope="session")
def rel_err():
    return _rel_err


# --------------------------------------------------------------------------- finite differences
# Taken on the configuration manifold (pin.integrate) from frame placements only, so that they
# share no code with pinocchio's Jacobians or accelerations.
def _placement(robot, data, q, fid) -> pin.SE3:
    pin.framesForwardKinematics(robot.model, data, q)
    return pin.SE3(data.oMf[fid])


def _fd_jacobian(robot, q, fid, ref, h=1e-6) -> np.ndarray:
    """(6, nv) frame Jacobian by central differences of oMf along q ⊕ ±h e_i."""
    m = robot.model
    d = m.createData()
    M0 = _placement(robot, d, q, fid)
    R0 = M0.rotation
    J = np.zeros((6, robot.nv))
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = h
        Mp = _placement(robot, d, pin.integrate(m, q, dq), fid)
        Mm = _placement(robot, d, pin.integrate(m, q, -dq), fid)
        dp = (Mp.translation - Mm.translation) / (2 * h)
        if ref == pin.ReferenceFrame.LOCAL:
            J[:3, i] = R0.T @ dp
            J[3:, i] = (pin.log3(R0.T @ Mp.rotation) - pin.log3(R0.T @ Mm.rotation)) / (2 * h)
        else:
            J[:3, i] = dp
            J[3:, i] = (pin.log3(Mp.rotation @ R0.T) - pin.log3(Mm.rotation @ R0.T)) / (2 * h)
    return J


def _second_derivative(f, h):
    """f''(0) by the 5-point stencil (error O(h⁴)); f maps t to an array."""
    return (-f(2 * h) + 16 * f(h) - 30 * f(0.0) + 16 * f(-h) - f(-2 * h)) / (12 * h * h)


def _first_derivative(f, h):
    """f'(0) by the 5-point stencil (error O(h⁴))."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def _fd_classical_acceleration(robot, q, v, fid, h=1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Classical acceleration [p̈; ω̇] of the frame along q(t) = q ⊕ v t (so q̈ = 0), world-aligned
    and local, from the placements alone: p̈ = d²p/dt², and ω̇ = φ̈(0) with φ(t) = log3(R(t) R0ᵀ)
    (world) or log3(R0ᵀ R(t)) (local); both hold at t = 0 because φ(0) = 0."""
    m = robot.model
    d = m.createData()
    R0 = _placement(robot, d, q, fid).rotation

    def at(t):
        M = _placement(robot, d, pin.integrate(m, q, v * t), fid)
        return np.concatenate([M.translation, pin.log3(M.rotation @ R0.T), pin.log3(R0.T @ M.rotation)])

    a = _second_derivative(at, h)
    world = np.concatenate([a[:3], a[3:6]])
    local = np.concatenate([R0.T @ a[:3], a[6:]])
    return world, local


@pytest.fixture(scope="session")
def fd():
    """Finite-difference references: ``fd.jacobian(robot, q, fid, ref)`` (6, nv) and
    ``fd.classical_acceleration(robot, q, v, fid) -> (world_aligned, local)``, plus the
    5-point stencils ``fd.d1(f, h)`` and ``fd.d2(f, h)`` of a function of t at t = 0."""
    return SimpleNamespace(
        jacobian=_fd_jacobian,
        classical_acceleration=_fd_classical_acceleration,
        d1=_first_derivative,
        d2=_second_derivative,
    )


FIRST_SECOND_SEED = 3


@pytest.fixture(scope="session")
def first_second():
    """``first_second(task, controller)``: the first simulated second of a behaviour (seed 3),
    run once per session and shared by the tests that read it (the determinism test of
    every behaviour and the behaviour-specific checks)."""
    from wbc.runner import RunConfig, run

    cache: dict = {}

    def get(task: str, controller: str):
        key = (task, controller)
        if key not in cache:
            cache[key] = run(RunConfig(task=task, controller=controller, duration=1.0, seed=get.seed))
        return cache[key]

    get.seed = FIRST_SECOND_SEED
    return get
