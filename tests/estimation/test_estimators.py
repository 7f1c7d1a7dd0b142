import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares

from filic.errors import FilicError
from filic.estimation.calibration import fit_torque_scale
from filic.estimation.estimators import METHODS, make_estimator
from filic.estimation.friction import FrictionModel
from filic.estimation.hold import JointHold
from filic.estimation.offline import OfflineEstimator
from filic.estimation.pinv import damped_inverse_singular_values, solve_transpose, solve_transpose_batch
from filic.estimation.twin import DigitalTwin
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState
from filic.sim.plant import GRAVITY, Payload, Plant


@pytest.fixture(scope="module")
def robot():
    return RobotConfig.load("airbot_play")


def _settled(plant, robot, q0, seconds, estimators=()):
    hold = JointHold(plant, DigitalTwin(robot), q0)
    for _ in range(int(seconds * 250)):
        hold.tick()
        state = plant.read()
        for est in estimators:
            est.update(state)
    return hold


@pytest.mark.parametrize("method", METHODS)
def test_ideal_static_payload_reads_plus_mg(robot, method):
    """Ideal plant (== twin): the estimate equals the true load, f_z = +m g, world frame, at the TCP."""
    plant = Plant(robot, profile="ideal", payloads=[Payload(1.0)])
    est = make_estimator(method, DigitalTwin(robot))
    _settled(plant, robot, robot.home_q_rad, 3.0, [est])
    wrench = est.update(plant.read())
    np.testing.assert_allclose(wrench[:3], [0.0, 0.0, GRAVITY], atol=0.05)
    np.testing.assert_allclose(wrench[3:], 0.0, atol=0.02)
    # TCP frame: the tool points down, so the load pulls along +z of the TCP frame, force reads -m g there
    _, rot = plant.tcp_pose()
    np.testing.assert_allclose(est.wrench_tcp()[:3], rot.T @ wrench[:3], atol=1e-4)
    assert est.wrench_tcp()[2] == pytest.approx(-GRAVITY, abs=0.06)


def _ik_tcp(twin, robot, target):
    def res(q):
        pos, rot = twin.forward_kinematics(q)
        return np.concatenate([pos - target, 0.3 * (rot[:, 2] - [0, 0, -1])])

    return least_squares(res, robot.home_q_rad).x


def test_pressing_on_the_desk_reads_negative_fz(robot):
    """Pushing the tool 1 cm into the desk: the robot pushes down, the estimate and the truth agree, f_z < 0."""
    plant = Plant(robot, profile="ideal", scene=robot.mjcf.parent / "scene.xml")
    twin = DigitalTwin(robot)
    est = make_estimator("inverse_dynamics", DigitalTwin(robot))
    q_above = _ik_tcp(twin, robot, np.array([0.32, 0.0, 0.02]))
    q_into = _ik_tcp(twin, robot, np.array([0.32, 0.0, -0.01]))
    hold = JointHold(plant, twin, q_above)
    for k in range(750):
        s = min(1.0, k / 400)
        hold.tick(q_target=(1 - s) * q_above + s * q_into)
    wrench = est.update(plant.read())
    truth = plant.true_wrench()
    assert plant.contact_active()
    assert truth[2] < -3.0
    # ~0.2 N apart with either desk friction model; the press relaxes to ~6 N (the desk contact creeps sideways
    # under the arm's lateral pull, scene.xml), hence 5 % rather than the 3 % the 8 N press of a sticking desk met
    assert wrench[2] == pytest.approx(truth[2], rel=0.05, abs=0.1)


def test_observer_beats_quasi_static_in_fast_free_motion(robot):
    """Free motion at speed, ideal plant: the true wrench is zero; ignoring inertia (qacc = 0) reads forces."""
    plant = Plant(robot, profile="ideal")
    twin = DigitalTwin(robot)
    ests = {m: make_estimator(m, DigitalTwin(robot)) for m in METHODS}
    hold = JointHold(plant, twin, robot.home_q_rad)
    err = {m: [] for m in METHODS}
    for k in range(500):
        t = k / 250
        amp = np.array([0.6, 0.3, 0.3, 0.5, 0.2, 0.5])
        w = 2 * np.pi * 1.0
        hold.tick(q_target=robot.home_q_rad + amp * np.sin(w * t), v_target=amp * w * np.cos(w * t))
        state = plant.read()
        for m, est in ests.items():
            f = est.update(state)
            if k > 100:
                err[m].append(np.linalg.norm(f[:3]))
    rms = {m: float(np.sqrt(np.mean(np.square(e)))) for m, e in err.items()}
    assert rms["inverse_dynamics"] > 0.5  # the quasi-static estimate mistakes inertia for contact
    assert rms["momentum_observer"] < 0.3 * rms["inverse_dynamics"]
    assert rms["inverse_dynamics_accel"] < 0.5 * rms["inverse_dynamics"]


def test_offline_matches_online(robot):
    rng = np.random.default_rng(3)
    twin = DigitalTwin(robot)
    t = np.arange(200) / 250.0
    q = robot.home_q_rad + 0.3 * np.sin(2 * np.pi * 0.7 * t)[:, None] * rng.uniform(0.5, 1, 6)
    v = np.gradient(q, t, axis=0)
    tau = rng.normal(0.0, 1.0, q.shape) + np.array([twin.gravity(x) for x in q])
    steps = rng.normal(0.0, 0.5, q.shape)  # the torque steps of the commands sent after each reading
    scale = rng.uniform(0.9, 1.1, 6)
    offline = OfflineEstimator(robot, torque_scale=scale)
    for method in ("inverse_dynamics", "momentum_observer"):
        est = make_estimator(method, DigitalTwin(robot))
        est.torque_scale = scale
        online = []
        for i in range(len(t)):
            online.append(est.update_arrays(q[i], v[i], tau[i], t[i]).copy())
            est.command_step(steps[i])
        batch = offline.relabel(q, v, tau, t, method=method, torque_step=steps)
        np.testing.assert_allclose(batch, np.array(online), atol=1e-6)
    without = offline.relabel(q, v, tau, t, method="momentum_observer")
    assert np.abs(without - batch).max() > 0.1  # the steps change the observer's estimate


def test_non_finite_and_wrong_shapes_raise(robot):
    est = make_estimator("inverse_dynamics", DigitalTwin(robot))
    good = JointState(q=robot.home_q_rad.copy(), v=np.zeros(6), tau=np.zeros(6))
    est.update(good)
    bad = JointState(q=robot.home_q_rad.copy(), v=np.zeros(6), tau=np.zeros(6))
    bad.tau[3] = np.nan
    with pytest.raises(FilicError, match="not finite on joint"):
        est.update(bad)
    with pytest.raises(FilicError, match="torque reading on joint"):
        est.update_arrays(bad.q, bad.v, bad.tau)  # the unchecked hot path still never returns NaN
    with pytest.raises(FilicError, match="expected \\(6,\\)"):
        est.update(JointState(q=np.zeros(5), v=np.zeros(5), tau=np.zeros(5)))
    with pytest.raises(FilicError, match="unknown estimator method"):
        make_estimator("magic", DigitalTwin(robot))
    with pytest.raises(FilicError, match="not finite"):
        OfflineEstimator(robot).relabel(np.full((3, 6), np.nan), np.zeros((3, 6)), np.zeros((3, 6)))


def test_tare_removes_a_constant_bias(robot):
    est = make_estimator("inverse_dynamics", DigitalTwin(robot))
    twin = DigitalTwin(robot)
    q = robot.home_q_rad
    offset = np.array([0.0, 0.3, -0.2, 0.05, 0.0, 0.0])
    states = [JointState(q=q, v=np.zeros(6), tau=twin.gravity(q) + offset) for _ in range(5)]
    assert np.linalg.norm(est.update(states[0])[:3]) > 0.5
    np.testing.assert_allclose(est.tare(states), offset, atol=1e-9)
    np.testing.assert_allclose(est.update(states[0]), 0.0, atol=1e-9)


def test_pinv_is_exact_when_conditioned_and_sane_at_singularities():
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(6, 6))
    r = rng.normal(size=6)
    np.testing.assert_allclose(solve_transpose(jac, r), np.linalg.solve(jac.T, r), rtol=1e-9)
    u, _, vt = np.linalg.svd(jac)
    singular = u @ np.diag([2.0, 1.0, 0.5, 0.3, 0.1, 1e-9]) @ vt
    f = solve_transpose(singular, r)
    assert np.all(np.isfinite(f)) and np.linalg.norm(f) < 1e3
    s = np.array([1.0, 0.02, 0.01, 0.0])
    np.testing.assert_allclose(damped_inverse_singular_values(s)[:2], [1.0, 50.0])
    assert damped_inverse_singular_values(s)[3] == 0.0
    batch = np.stack([jac, singular, rng.normal(size=(6, 6))])
    rs = rng.normal(size=(3, 6))
    expected = np.array([solve_transpose(batch[i], rs[i]) for i in range(3)])
    np.testing.assert_allclose(solve_transpose_batch(batch, rs), expected, rtol=1e-7, atol=1e-9)
    seven = rng.normal(size=(2, 6, 7))
    r7 = rng.normal(size=(2, 7))
    np.testing.assert_allclose(
        solve_transpose_batch(seven, r7)[0], np.linalg.pinv(seven[0].T) @ r7[0], rtol=1e-8
    )


def test_friction_identification_recovers_coefficients():
    rng = np.random.default_rng(1)
    v = rng.uniform(-2, 2, (2000, 2))
    fc, b = np.array([0.4, 0.1]), np.array([0.2, 0.05])
    residual = fc * np.tanh(v / 0.02) + b * v + rng.normal(0, 0.01, v.shape)
    model = FrictionModel.identify(v, residual)
    np.testing.assert_allclose(model.coulomb_nm, fc, atol=0.01)
    np.testing.assert_allclose(model.viscous_nm_s_per_rad, b, atol=0.01)


def test_torque_scale_fit_recovers_scale():
    rng = np.random.default_rng(2)
    expected = rng.normal(0, 3, (6, 4))
    true_scale = np.array([1.05, 0.96, 1.0, 1.2])
    loaded = expected / true_scale + 1.0
    scale = fit_torque_scale(loaded, np.ones_like(loaded), expected)
    np.testing.assert_allclose(scale, true_scale, rtol=1e-9)


def test_stiction_band_shrinks_residuals_at_rest_only() -> None:
    """With ``stiction`` a residual within the friction's static band reads as no torque at rest; sliding joints
    and the tare are unaffected."""
    from filic.estimation.estimators import make_estimator
    from filic.estimation.friction import FrictionModel
    from filic.estimation.twin import DigitalTwin
    from filic.robots.config import RobotConfig

    robot = RobotConfig.load("airbot_play")
    twin = DigitalTwin(robot)
    q = np.array(robot.home_q_rad, dtype=float)
    rest, sliding = np.zeros(6), np.full(6, 1.0)
    friction = FrictionModel(np.full(6, 0.3), np.zeros(6))
    plain = make_estimator("inverse_dynamics", twin, friction)
    banded = make_estimator("inverse_dynamics", DigitalTwin(robot), friction)
    banded.stiction = True
    twin.sync(q, rest)
    tau_g = twin.bias().copy()
    push = np.array([0.2, -0.5, 0.0, 0.0, 0.0, 0.0])  # 0.2 Nm inside the band, 0.5 Nm beyond it
    plain.update_arrays(q, rest, tau_g + push)
    banded.update_arrays(q, rest, tau_g + push)
    np.testing.assert_allclose(plain.residual, push, atol=1e-9)
    np.testing.assert_allclose(banded.residual, [0.0, -0.2, 0, 0, 0, 0], atol=1e-9)
    twin.sync(q, sliding)
    tau_slide = twin.bias() + friction.torque(sliding) + push
    banded.update_arrays(q, sliding, tau_slide)
    np.testing.assert_allclose(banded.residual, push, atol=2e-3)  # the band fades out once sliding
    from filic.robots.interface import JointState

    bias = banded.tare([JointState(q, rest, tau_g + push)])
    np.testing.assert_allclose(bias, push, atol=1e-9)  # the tare takes the whole residual
    assert banded.stiction


def test_load_tare_identifies_a_tool_load_and_follows_it_through_the_pose(robot):
    """A load the twin does not know: the joint tare is right at its own pose only, the load tare everywhere.

    The truth is a second model whose tool body weighs 0.5 kg more (MuJoCo's own gravity torques, not the
    estimator's Jacobian formula)."""
    truth = DigitalTwin(robot)
    truth.model.body_mass[mujoco.mj_name2id(truth.model, mujoco.mjtObj.mjOBJ_BODY, "tool")] += 0.5
    q0, q1 = robot.home_q_rad, robot.home_q_rad + np.array([0.4, -0.3, 0.35, 0.3, -0.4, 0.2])

    def readings(q):
        return [JointState(q=q, v=np.zeros(6), tau=truth.gravity(q).copy()) for _ in range(3)]

    joint = make_estimator("inverse_dynamics", DigitalTwin(robot))
    load = make_estimator("inverse_dynamics", DigitalTwin(robot))
    load.track_load("tool")
    joint.tare(readings(q0))
    # tare readings that wobble a little: the fit uses every reading's own pose
    load.tare([*readings(q0 + np.array([0.0, 0.05, -0.04, 0.0, 0.03, 0.0]))[:1], *readings(q0)])
    assert joint.load_kg == 0.0 and load.load_kg == pytest.approx(0.5, abs=1e-9)
    for est in (joint, load):
        np.testing.assert_allclose(est.update(readings(q0)[0]), 0.0, atol=1e-9)  # the same at the tare's pose
    assert np.linalg.norm(joint.update(readings(q1)[0])[:3]) > 0.5
    np.testing.assert_allclose(load.update(readings(q1)[0]), 0.0, atol=1e-6)
    # bad input: a body the twin lacks; a "load" that is a hand on the tool
    with pytest.raises(FilicError, match="body 'gripper'"):
        load.track_load("gripper")
    heavy = [JointState(q=q0, v=np.zeros(6), tau=s.tau + 12.0 * (s.tau - joint.twin.gravity(q0)) / 0.5)
             for s in readings(q0)]
    with pytest.raises(FilicError, match="something touching it"):
        load.tare(heavy)


def _ideal_free_motion(robot, estimator, with_steps: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The calibration's free-motion excitation on an exact twin (``ideal``, seed 1) for 4 s, fed to ``estimator``
    with each command's torque step (or zeros without ``with_steps``): (v rad/s, residual Nm) after the warm-up."""
    from filic.estimation.calibration import FrictionExcitation, free_motion_residuals

    plant = Plant(robot, profile="ideal", seed=1)
    twin = DigitalTwin(robot)
    hold = JointHold(plant, twin, robot.home_q_rad)

    def step(q: np.ndarray, v: np.ndarray) -> tuple[JointState, np.ndarray]:
        hold.tick(q_target=q, v_target=v)
        return plant.read(), hold.torque_step if with_steps else np.zeros(6)

    return free_motion_residuals(step, FrictionExcitation(robot, twin), estimator, 4.0)


def test_the_observer_follows_the_sawtooth_of_a_held_set_point(robot):
    """An exact twin (``ideal``) in free motion: the residual is ~0. The set-point is held between commands, so the
    motors' torque steps at each command and falls back as the joint follows; an observer that integrates the
    torque from the reading before the step read ``-kp T / 2 v`` (~0.2 v Nm on the upper arm, kp 100, T 4 ms)."""
    from filic.estimation.estimators import MomentumObserver

    def run(with_steps: bool) -> tuple[np.ndarray, np.ndarray]:
        return _ideal_free_motion(robot, MomentumObserver(DigitalTwin(robot)), with_steps)

    v, residual = run(True)
    assert np.abs(v).max() > 1.0  # fast motion
    rms = np.sqrt(np.mean(residual**2, axis=0))
    assert rms.max() < 0.05, rms
    _, without = run(False)
    rms_without = np.sqrt(np.mean(without**2, axis=0))
    assert rms_without[:3].min() > 0.1 and rms_without.max() > 3 * rms.max(), rms_without


def test_friction_identified_on_the_plant_matches_its_coulomb_and_viscous_terms(robot):
    """Free motion of the plant with the identified friction of the AIRBOT Play (``friction_only``): the Coulomb
    levels within 0.03 Nm and the viscous terms within 0.06 Nm s/rad on every joint (the reading's torque is 0.5 ms
    older than its position, which adds ~kp 0.25 ms to the upper arm's viscous terms)."""
    from filic.estimation.calibration import identify_friction
    from filic.sim.profiles import get_profile

    profile = get_profile("friction_only")
    model = identify_friction(robot, "friction_only", seconds=6.0, seed=2)
    np.testing.assert_allclose(model.coulomb_nm, profile.frictionloss_nm, atol=0.03)
    np.testing.assert_allclose(model.viscous_nm_s_per_rad, profile.damping_nm_s_per_rad, atol=0.06)


def test_the_period_mean_reads_the_sawtooth_s_mean_in_motion_and_the_reading_at_rest(robot):
    """``period_mean``: an exact twin (``ideal``) in free motion, with inertia (``inverse_dynamics_accel``). The
    reading just before each command is the bottom of the torque's sawtooth, ~kp T / 2 v below the mean that moves
    the arm; the period's mean (the trapezoid of the reading and the previous reading plus its step) removes most of
    it. A joint that does not move (in contact, at rest) keeps each step: the mean is then the reading itself."""
    from filic.estimation.estimators import SINGLE_READING_METHODS, AccelInverseDynamicsEstimator

    assert SINGLE_READING_METHODS == ("inverse_dynamics", "inverse_dynamics_accel")

    def run(period_mean: bool) -> tuple[np.ndarray, np.ndarray]:
        est = AccelInverseDynamicsEstimator(DigitalTwin(robot))
        est.period_mean = period_mean
        return _ideal_free_motion(robot, est)

    v, mean = run(True)
    _, bottom = run(False)
    assert np.abs(v).max() > 1.0  # fast motion
    rms_mean = np.sqrt(np.mean(mean[:, :3] ** 2, axis=0))
    rms_bottom = np.sqrt(np.mean(bottom[:, :3] ** 2, axis=0))
    assert np.all(rms_mean < 0.5 * rms_bottom), (rms_mean, rms_bottom)
    # the bottom's error is the sawtooth: it follows -v on the upper arm
    assert all(np.corrcoef(v[:, j], bottom[:, j])[0, 1] < -0.8 for j in range(3))

    # at rest under a growing push: each command steps the torque and the joint does not follow
    est = make_estimator("inverse_dynamics", DigitalTwin(robot))
    est.period_mean = True
    q0 = robot.home_q_rad
    still = make_estimator("inverse_dynamics", DigitalTwin(robot))
    tau = np.zeros(6)
    step_nm = np.array([0.2, -0.1, 0.05, 0.0, 0.0, 0.0])
    for k in range(5):
        s = JointState(q=q0, v=np.zeros(6), tau=tau, t=k / 250)
        np.testing.assert_allclose(est.update(s), still.update(s), atol=1e-9)
        est.command_step(step_nm)
        tau = tau + step_nm
    # a bad reading is refused and does not poison the next
    with pytest.raises(FilicError, match="non-finite joint torque"):
        est.update_arrays(q0, np.zeros(6), np.full(6, np.nan), 1.0)
    assert np.isfinite(est.update_arrays(q0, np.zeros(6), tau, 1.004)).all()
