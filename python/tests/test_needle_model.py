"""steer.NeedleModel (the bundled needle plants and sensors by name) against independent
computations: the thesis's equations (2.5-2.8, 3.5) integrated by an RK4 written in numpy below,
the same model handed to steer.Model as numpy callables, and EM on data drawn in numpy with the
thesis's Table 2.1 settings."""

import numpy as np
import pytest

import steer

LAMBDA = 1.0  # the unit-norm gain, 1/s (the thesis's)


def mnm(x, u, kappa):
    """Thesis Eqs 2.5-2.7: p' = h v, h' = kappa v (h x B) x h + lambda h (1 - |h|^2),
    B' = omega x B + lambda B (1 - |B|^2)."""
    h, b, v, w = x[3:6], x[6:9], u[0], u[1:4]
    return np.concatenate([h * v,
                           kappa * v * np.cross(np.cross(h, b), h) + LAMBDA * h * (1 - h @ h),
                           np.cross(w, b) + LAMBDA * b * (1 - b @ b)])


def bicycle(x, u, inverse_length):
    """Thesis Eq 2.8: h_t' = (1/l) v ((h x B) x h) / (B.h) + lambda h (1 - |h|^2)."""
    h, b, v, w = x[3:6], x[6:9], u[0], u[1:4]
    return np.concatenate([h * v,
                           inverse_length * v * np.cross(np.cross(h, b), h) / (b @ h)
                           + LAMBDA * h * (1 - h @ h),
                           np.cross(w, b) + LAMBDA * b * (1 - b @ b)])


def tip(x, u, kappa):
    """Thesis Eq 3.5 with the field vector B (T) as the input."""
    h, v, b = x[3:6], u[0], u[1:4]
    return np.concatenate([h * v, kappa * v * np.cross(np.cross(h, b), h) + LAMBDA * h * (1 - h @ h)])


def rk4(g, x, u, p, dt, substeps=1):
    h = dt / substeps
    for _ in range(substeps):
        k1 = g(x, u, p)
        k2 = g(x + h / 2 * k1, u, p)
        k3 = g(x + h / 2 * k2, u, p)
        k4 = g(x + h * k3, u, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


X9 = np.array([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0])  # heading and field along -y


def s_turn(steps, omega=0.25, speed=0.002):
    """2 mm/s, the field turning about z at +omega, then -omega (rad/s)."""
    u = np.zeros((steps, 4))
    u[:, 0] = speed
    u[: steps // 2, 3] = omega
    u[steps // 2:, 3] = -omega
    return u


def numpy_trajectory(g, x0, u, p, dt):
    xs = [x0]
    for k in range(len(u)):
        xs.append(rk4(g, xs[-1], u[k], p, dt))
    return np.array(xs)


def model(plant, sensors, nx, dt, kappa, q=1e-7):
    m0 = X9 if nx == 9 else np.array([0.0, 0.0, 0.0, 0.0, -1.0, 0.0])
    return steer.NeedleModel(plant, sensors, Q=np.eye(nx) * q, m0=m0, P0=np.eye(nx) * 1e-6,
                             kappa=kappa, dt=dt)


@pytest.mark.parametrize("plant,g,nx,p", [("magnetic", mnm, 9, 10.0), ("bicycle", bicycle, 9, 5.0),
                                          ("tip", tip, 6, 455.0)])
def test_the_plants_step_as_the_thesis_equations(plant, g, nx, p):
    dt = 0.27
    u = s_turn(60)
    x0 = X9.copy() if nx == 9 else np.array([0.0, 0.0, 0.0, 0.0, -1.0, 0.0])
    if plant == "bicycle":  # the field 30 degrees off the heading (the model is singular at 90)
        x0[6:9] = [0.5, -np.sqrt(3) / 2, 0.0]
    if plant == "tip":
        u[:, 1:4] = [0.02, 0.0, 0.0]  # 20 mT along x, across the heading
    m = model(plant, {"camera": ("position", np.eye(3) * 1e-8)}, nx, dt, p)
    got = m.simulate(x0, u)
    want = numpy_trajectory(g, x0, u, p, dt)
    assert got.shape == (61, nx)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(m.measure(got)["camera"], got[:, :3])


@pytest.fixture(scope="module")
def camera_data():
    """The magnetic needle with process noise, seen by a position camera at 18 Hz with 10 % of
    the frames dropped (seeded; drawn in numpy)."""
    rng = np.random.default_rng(20261218)
    dt, steps, kappa = 1 / 18, 200, 10.0
    u = s_turn(steps - 1)
    x = X9.copy()
    ys = []
    for k in range(steps):
        ys.append(x[:3] + rng.normal(scale=1e-4, size=3))
        if k < steps - 1:
            x = rk4(mnm, x, u[k], kappa, dt) + rng.normal(scale=np.sqrt(1e-7 * dt), size=9)
    y = np.array(ys)
    y[rng.random(steps) < 0.1] = np.nan
    return dt, u, y


def test_the_filter_is_the_callable_model_of_the_same_equations(camera_data):
    dt, u, y = camera_data
    kappa, q, r = 10.0, 1e-7, np.eye(3) * 1e-8
    bundled = model("magnetic", {"camera": ("position", r)}, 9, dt, kappa, q)
    callables = steer.Model(lambda x, u, p, t: rk4(mnm, x, u, p[0], dt), lambda x, u, p, t: x[:3],
                            9, 3, np.eye(9) * q * dt, r, X9, np.eye(9) * 1e-6, params=[kappa], dt=dt,
                            jacobian_h=lambda x, u, p, t: np.eye(3, 9))
    # the UKF evaluates the plant at points only: the two agree to rounding
    for got, want in zip(bundled.smooth(y, u, method="ukf"), callables.smooth(y, u=u, method="ukf")):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    # the EKF: dual numbers against central differences (about 1e-10 relative)
    means, covs = bundled.filter(y, u)
    cmeans, ccovs = callables.filter(y, u=u)
    np.testing.assert_allclose(means, cmeans, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covs, ccovs, rtol=0, atol=1e-7 * np.abs(ccovs).max())
    assert abs(bundled.loglikelihood(y, u) - callables.loglikelihood(y, u=u)) < 1e-6


def test_a_sensor_without_samples_changes_nothing(camera_data):
    dt, u, y = camera_data
    r = np.eye(3) * 1e-8
    alone = model("magnetic", {"camera": ("position", r)}, 9, dt, 10.0)
    two = model("magnetic", {"camera": ("position", r), "field": ("field", np.eye(3) * 1e-4)}, 9, dt, 10.0)
    silent = np.full((len(y), 3), np.nan)
    for got, want in zip(two.filter({"camera": y, "field": silent}, u), alone.filter(y, u)):
        np.testing.assert_array_equal(got, want)
    # a dict may also leave the sensor out
    for got, want in zip(two.filter({"camera": y}, u), alone.filter(y, u)):
        np.testing.assert_array_equal(got, want)


def test_a_multi_rate_field_sensor_narrows_the_field_only_where_it_samples(camera_data):
    dt, u, y = camera_data
    field = np.full((len(y), 3), np.nan)
    field[::6] = 0.0  # every sixth step, 3 Hz (values irrelevant to the covariance)
    m = model("magnetic", {"camera": ("position", np.eye(3) * 1e-8), "field": ("field", np.eye(3) * 1e-6)},
              9, dt, 10.0)
    _, covs = m.filter({"camera": y, "field": field}, u)
    var_bz = covs[:, 7, 7]
    # each field sample lowers Var(B_y) below the step before; between samples it grows
    assert all(var_bz[k] < var_bz[k - 1] for k in range(6, len(y), 6))
    assert all(var_bz[k] > var_bz[k - 1] for k in range(2, len(y)) if k % 6 != 0)


@pytest.fixture(scope="module")
def table21_data():
    """The thesis's Table 2.1 setting, drawn in numpy: kappa = 10 1/m, Q = R = 5e-7 (per second,
    scalar), 100 full-state samples 0.27 s apart, the truth integrated by RK4 in 10 substeps."""
    rng = np.random.default_rng(7)
    dt, steps, kappa, q, r = 0.27, 100, 10.0, 5e-7, 5e-7
    u = s_turn(steps - 1)
    x, ys = X9.copy(), []
    for k in range(steps):
        ys.append(x + rng.normal(scale=np.sqrt(r), size=9))
        if k < steps - 1:
            x = rk4(mnm, x, u[k], kappa, dt, substeps=10) + rng.normal(scale=np.sqrt(q * dt), size=9)
    return dt, u, np.array(ys)


def test_em_identifies_kappa_as_table_2_1_does(table21_data):
    dt, u, y = table21_data
    q, r = 5e-7, 5e-7
    m = steer.NeedleModel("magnetic", {"state": ("full_state", np.eye(9) * r * 10)}, Q=np.eye(9) * q * 0.1,
                          m0=y[0], P0=np.eye(9) * r * 10, kappa=15.0, dt=dt)
    m.em(y, u, n_iter=100, q_structure="scalar", r_structure="scalar")
    assert m.em_outcome["status"] == "converged", m.em_outcome
    # the thesis: within 0.62 % of kappa_true on its draws at N = 100; this draw (numpy's, an
    # S-turn) gives 9.926, 0.74 % low
    assert abs(m.kappa - 10.0) / 10.0 < 0.01
    assert m.em_kappa[-1] == m.kappa and len(m.em_kappa) == len(m.em_loglikelihoods)
    assert np.all(np.diff(m.em_loglikelihoods) > -1e-6 * np.abs(m.em_loglikelihoods[:-1]))
    # Q and R within the thesis's "130-2040 %" band (Q, R error at N = 100 is large)
    assert 0.1 < m.Q[0, 0] / q < 10 and 0.1 < m.R["state"][0, 0] / r < 10


def test_names_and_units():
    m = model("magnetic", {"camera": ("position_xy", np.eye(2))}, 9, 0.1, 10.0)
    assert m.state_names[:4] == ["px [m]", "py [m]", "pz [m]", "hx"]
    assert m.input_names[0] == "v [m/s]" and m.parameter_name == "kappa [1/m]"
    t = model("tip", {"camera": ("tip_camera", np.eye(4))}, 6, 0.1, 455.0)
    assert t.parameter_name == "kappa [1/(m*T)]" and t.input_names[1] == "Bx [T]"
    assert t.sensor_names == ["camera"] and t.plant == "tip"
    t.set_r("camera", np.eye(4) * 2)
    np.testing.assert_array_equal(t.R["camera"], np.eye(4) * 2)


@pytest.mark.parametrize("build,message", [
    (lambda: model("helical", {"c": ("position", np.eye(3))}, 9, 0.1, 10.0), "unknown plant `helical`"),
    (lambda: model("magnetic", {"c": ("lidar", np.eye(3))}, 9, 0.1, 10.0), "unknown sensor `lidar`"),
    (lambda: model("tip", {"c": ("field", np.eye(3))}, 6, 0.1, 455.0), "9-state plants"),
    (lambda: model("magnetic", {"c": ("position", np.eye(2))}, 9, 0.1, 10.0), "expected (3, 3)"),
    (lambda: model("magnetic", {}, 9, 0.1, 10.0), "at least one sensor"),
    (lambda: model("magnetic", {"c": ("position", np.eye(3))}, 9, -1.0, 10.0), "dt"),
])
def test_bad_models_are_refused_by_name(build, message):
    with pytest.raises(steer.SteerError, match=message.replace("(", r"\(").replace(")", r"\)")):
        build()


def test_bad_data_is_refused_by_name(camera_data):
    dt, u, y = camera_data
    m = model("magnetic", {"camera": ("position", np.eye(3) * 1e-8)}, 9, dt, 10.0)
    with pytest.raises(steer.SteerError, match="no sensor `lidar`"):
        m.filter({"lidar": y}, u)
    with pytest.raises(steer.SteerError, match=r"expected \(T, 4\)"):
        m.filter(y, u[:, :3])
    with pytest.raises(steer.SteerError, match="rows for"):
        m.filter(y, np.vstack([u, u]))
    bad = y.copy()
    bad[4, 0] = np.inf
    with pytest.raises(steer.SteerError, match="row 4 has an infinite value"):
        m.filter(bad, u)
    with pytest.raises(steer.SteerError, match="em_vars"):
        m.em(y, u, em_vars=["A"])
