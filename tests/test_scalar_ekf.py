"""`ScalarStateEKF`: its float fast path is filterpy's own predict/update, to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from stiffgrip.estimation.scalar_ekf import ScalarStateEKF

PRIOR = ("x", "P", "x_prior", "P_prior")
POSTERIOR = (*PRIOR, "x_post", "P_post", "S", "SI", "K", "y", "z")


def _pair(dim_x: int, dim_z: int) -> tuple[ExtendedKalmanFilter, ScalarStateEKF]:
    filters = ExtendedKalmanFilter(dim_x=dim_x, dim_z=dim_z), ScalarStateEKF(dim_x, dim_z)
    for kf in filters:
        kf.x = np.full((dim_x, 1), 0.05)
        kf.P = np.eye(dim_x) * 1e-4
        kf.F = np.eye(dim_x) * 0.999
        kf.B = np.ones((dim_x, 1))
        kf.Q = np.eye(dim_x) * 1e-8
    return filters


def _assert_same(reference: ExtendedKalmanFilter, fast: ScalarStateEKF,
                 names: tuple[str, ...] = POSTERIOR, rtol: float = 1e-12) -> None:
    for name in names:
        expected, actual = getattr(reference, name), getattr(fast, name)
        assert isinstance(actual, np.ndarray), name
        assert actual.shape == np.shape(expected), name
        np.testing.assert_allclose(actual, np.asarray(expected, dtype=float), rtol=rtol,
                                   atol=1e-300, err_msg=name)


@pytest.mark.parametrize("rows", [1, 2])
@pytest.mark.parametrize("seed", range(5))
def test_fast_path_equals_filterpy(rows: int, seed: int) -> None:
    """Step by step from the same state: the same numbers to rounding (the 2x2 S is inverted
    in closed form here and by LU in scipy, so ill-conditioned S differ by cond(S) eps)."""
    rng = np.random.default_rng(seed)
    reference, fast = _pair(1, rows)
    for _ in range(200):
        fast.x, fast.P = reference.x.copy(), reference.P.copy()
        u = np.array([[rng.normal(0, 1e-3)]])
        H = rng.normal(0, 50, (rows, 1))
        z = rng.normal(0, 1, (rows, 1))
        hx = rng.normal(0, 1, (rows, 1))
        root = rng.normal(0, 1e-2, (rows, rows))
        R = root @ root.T + np.eye(rows) * 1e-6  # correlated rows exercise the full 2x2 inverse
        for kf in (reference, fast):
            kf.predict(u=u)
        _assert_same(reference, fast, PRIOR)
        for kf in (reference, fast):
            kf.update(z, HJacobian=lambda x, H=H: H, Hx=lambda x, hx=hx: hx, R=R)
        _assert_same(reference, fast, rtol=1e-10 if rows == 2 else 1e-12)


def test_long_run_stays_with_filterpy() -> None:
    """2000 steps left to run on their own, with the diagonal R a session uses."""
    rng = np.random.default_rng(7)
    reference, fast = _pair(1, 2)
    R = np.diag([1e-6, 4.0])
    for _ in range(2000):
        u = np.array([[rng.normal(0, 1e-4)]])
        H = np.array([[-30.0 + rng.normal(0, 1)], [5000.0]])
        z = rng.normal(0, 1, (2, 1))
        for kf in (reference, fast):
            kf.predict(u=u)
            kf.update(z, HJacobian=lambda x, H=H: H, Hx=lambda x, H=H: H @ x, R=R)
    _assert_same(reference, fast, rtol=1e-9)


def test_scalar_control_is_accepted_as_filterpy_does() -> None:
    reference, fast = _pair(1, 1)
    for kf in (reference, fast):
        kf.predict(u=2e-3)
    _assert_same(reference, fast, PRIOR)


@pytest.mark.parametrize("case", ["wide state", "scalar R", "no measurement", "residual"])
def test_other_calls_go_to_filterpy(case: str) -> None:
    dim_x = 2 if case == "wide state" else 1
    reference, fast = _pair(dim_x, 1)
    H = np.ones((1, dim_x)) * 30.0
    z = np.array([[0.3]])
    arguments: dict = {"R": np.array([[1e-2]])}
    if case == "scalar R":
        arguments["R"] = 1e-2
    if case == "no measurement":
        z = None
    if case == "residual":
        arguments["residual"] = lambda a, b: a - b
    for kf in (reference, fast):
        kf.predict(u=np.array([[1e-3]]))
        kf.update(z, HJacobian=lambda x: H, Hx=lambda x: H @ x, **arguments)
    for name in ("x", "P", "x_post", "P_post"):
        np.testing.assert_allclose(getattr(fast, name), getattr(reference, name), rtol=1e-12)
    if z is not None:
        np.testing.assert_allclose(fast.K, reference.K, rtol=1e-12)


def test_prior_and_posterior_are_not_aliased() -> None:
    _, fast = _pair(1, 1)
    fast.predict(u=np.array([[1e-3]]))
    fast.update(np.array([[0.2]]), HJacobian=lambda x: np.array([[20.0]]),
                Hx=lambda x: 20.0 * x, R=np.array([[1e-2]]))
    posterior = fast.x_post.item(0)
    fast.x[0, 0] = 123.0  # CompressionEKF clamps x in place at the jaw's stops
    assert fast.x_post.item(0) == posterior
    assert fast.x_prior.item(0) != 123.0
