"""The real-time control loop (``marlmpc fly``, ``marlmpc.deploy.loop``) and its backends: the
loop's pacing, deadline misses and failsafes on a fake clock; the sim backend flying a
shipped policy's episode to the evaluation's outcome; the cflib backend's unit mapping,
failsafes and link errors with a fake Crazyflie (no radio, no cflib)."""

import json
import math
import socket
import sys
import time
import tomllib
import types
from pathlib import Path

import crazyflow
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from crazyflow.control.transform import force2pwm

from marlmpc.cli.fly import fly
from marlmpc.deploy import crazyflie as cfl
from marlmpc.deploy.export import export_run
from marlmpc.deploy.flight import fly_policy
from marlmpc.deploy.loop import FlightAborted, LoopConfig, Reading, run_loop, timing_summary
from marlmpc.deploy.mocap import (
    Kinematics,
    Measured,
    Pose,
    UdpPoseSource,
    landing_reading_fn,
    measured_landing_state,
)
from marlmpc.deploy.sim import SimPlant
from marlmpc.envs import make
from marlmpc.envs.rover import body_velocity
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.evaluate import evaluate_run, run_episodes
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.resources import pretrained_dir

PRETRAINED = pretrained_dir()
PERIOD = 0.02


class FakeClock:
    """Monotonic time that moves only when slept through or worked in (1 us per read)."""

    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        self.t += 1e-6
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)


class FakePolicy:
    """A DeployedPolicy's interface: commands a fixed command; its memory counts calls."""

    def __init__(self, commands, clock=None, cost_s=0.0):
        self.agents = tuple(commands)
        self.commands, self.clock, self.cost_s = commands, clock, cost_s
        self.memories = {a: [] for a in self.agents}

    def initial_memory(self, agent):
        return np.zeros(1)

    def act(self, agent, obs, mpc_x0, memory):
        self.memories[agent].append(float(memory[0]))
        if self.clock is not None:
            self.clock.t += self.cost_s
        command = np.asarray(self.commands[agent], np.float32)[None]
        return np.zeros_like(command), command, memory + 1


class FakePlant:
    """A plant whose tick k takes ``work[k]`` s (default 1 ms) and whose reading at tick k
    is ``age[k]`` s old."""

    def __init__(self, clock, ticks, work=None, age=None, fail_at=None):
        self.clock, self.ticks = clock, ticks
        self.work, self.age, self.fail_at = work or {}, age or {}, fail_at
        self.k = 0
        self.events = []

    def start(self):
        self.events.append("start")

    def arm(self):
        self.events.append("arm")

    def read(self):
        obs = {"drone": np.zeros(3, np.float32)}
        return Reading(obs, {"drone": np.zeros(2, np.float32)}, self.age.get(self.k, 0.0))

    def send(self, commands):
        if self.k == self.fail_at:
            raise RuntimeError("boom")
        self.clock.t += self.work.get(self.k, 0.001)
        self.k += 1

    def finished(self):
        return self.k >= self.ticks

    def stop(self):
        self.events.append("stop")

    def failsafe(self, reason):
        self.events.append(f"failsafe: {reason}")

    def record(self):
        return {"k": np.asarray(self.k)}


def _fly_fake(plant, clock, config=None, policy=None):
    policy = policy or FakePolicy({"drone": [0.0, 1.0]})
    config = config or LoopConfig(rate_hz=1 / PERIOD)
    return policy, run_loop(policy, plant, config, clock=clock, sleep=clock.sleep)


# ----------------------------------------------------------------------------- the loop
def test_loop_paces_ticks_counts_misses_and_carries_memory():
    clock = FakeClock()
    # Tick 3 overruns into the next period (a miss), tick 6 past two releases (a miss that
    # drops one release).
    plant = FakePlant(clock, ticks=10, work={3: 0.025, 6: 0.045})
    policy, flight = _fly_fake(plant, clock)
    assert plant.events == ["start", "arm", "stop"]
    assert flight.ticks == 10 and flight.ended_by == "finished"
    assert flight.missed == [k in (3, 6) for k in range(10)]
    assert flight.skipped == [1 if k == 6 else 0 for k in range(10)]
    releases = np.asarray(flight.release_s) / PERIOD
    np.testing.assert_allclose(releases, [0, 1, 2, 3, 4, 5, 6, 8, 9, 10], atol=1e-6)
    late = np.asarray(flight.start_s) - np.asarray(flight.release_s)
    # Only the tick after each miss starts late: after tick 3 by 5 ms, after 6 by 5 ms.
    np.testing.assert_allclose(late, [0, 0, 0, 0, 0.005, 0, 0, 0.005, 0, 0], atol=1e-4)
    # Warm-up: two calls (memory 0 then 1); then the episode from a fresh memory, carried.
    assert policy.memories["drone"] == [0.0, 1.0] + [float(k) for k in range(10)]
    summary = timing_summary(flight)
    assert summary["deadline_misses"] == 2 and summary["longest_miss_streak"] == 1
    assert summary["skipped_releases"] == 1
    assert summary["period_s"]["median"] == pytest.approx(PERIOD, abs=1e-4)
    arrays = flight.arrays()
    assert arrays["obs/drone"].shape == (10, 3) and arrays["command/drone"].shape == (10, 2)
    assert arrays["plant/k"].tolist() == list(range(1, 11))


def test_a_streak_of_deadline_misses_triggers_the_failsafe():
    clock = FakeClock()
    plant = FakePlant(clock, ticks=50, work=dict.fromkeys(range(5, 50), 0.03))
    config = LoopConfig(rate_hz=1 / PERIOD, max_missed_deadlines=3)
    _, flight = _fly_fake(plant, clock, config)
    assert flight.ended_by == "deadline misses" and flight.ticks == 8
    assert plant.events[-1] == "failsafe: deadline misses" and "stop" not in plant.events


def test_a_stale_reading_triggers_the_failsafe_before_acting():
    clock = FakeClock()
    plant = FakePlant(clock, ticks=50, age={4: 0.15})
    policy, flight = _fly_fake(plant, clock, LoopConfig(rate_hz=1 / PERIOD, lost_tracking_s=0.1))
    assert flight.ended_by == "lost tracking" and flight.ticks == 4
    assert plant.events[-1] == "failsafe: lost tracking"
    assert len(policy.memories["drone"]) == 2 + 4


def test_an_error_in_a_tick_hands_over_to_the_failsafe_and_is_raised():
    clock = FakeClock()
    plant = FakePlant(clock, ticks=50, fail_at=2)
    with pytest.raises(FlightAborted, match="aborted by RuntimeError: boom") as err:
        _fly_fake(plant, clock)
    assert plant.events[-1] == "failsafe: error: RuntimeError: boom"
    assert err.value.flight.ticks == 2 and isinstance(err.value.__cause__, RuntimeError)


def test_without_realtime_nothing_waits_and_deadlines_are_not_judged():
    clock = FakeClock()
    plant = FakePlant(clock, ticks=5, work={2: 0.5})
    _, flight = _fly_fake(plant, clock, LoopConfig(realtime=False))
    summary = timing_summary(flight)
    assert summary["deadline_misses"] is None and summary["period_s"] is None
    assert not any(flight.missed)


def test_the_wall_clock_loop_is_never_faster_than_its_rate():
    assert LoopConfig().realtime and LoopConfig().rate_hz == 50.0
    clock = time.perf_counter
    plant = FakePlant(types.SimpleNamespace(t=0.0), ticks=6)
    policy = FakePolicy({"drone": [0.0, 1.0]})
    flight = run_loop(policy, plant, LoopConfig(rate_hz=100.0), clock=clock)
    assert flight.start_s[-1] >= 5 * 0.01 - 1e-4


def test_loop_settings_reject_nonsense():
    with pytest.raises(ValueError, match="rate_hz"):
        LoopConfig(rate_hz=0)
    with pytest.raises(ValueError, match="max_missed_deadlines"):
        LoopConfig(max_missed_deadlines=0)


# ----------------------------------------------------------------------------- sim backend
@pytest.fixture(scope="module")
def landing_artifact(tmp_path_factory):
    return export_run(PRETRAINED / "landing_mlp_256x2", tmp_path_factory.mktemp("fly") / "mlp")


_EVAL_RESULT = {"Success": "landed", "Crash": "crashed", "Out of bounds": "out_of_bounds"}


def test_sim_flies_a_landing_episode_as_the_evaluation_does(landing_artifact, tmp_path):
    summary = fly_policy(landing_artifact, episodes=1, seed=0, realtime=False, log=tmp_path)
    report, results = evaluate_run(PRETRAINED / "landing_mlp_256x2", episodes=1, seed=0)
    trial = report["table"]["trials"][0]
    episode = summary["episodes"][0]
    assert episode["result"] == _EVAL_RESULT.get(trial["result"], "timeout")
    assert episode["steps"] == int(results.finals["length"][0])
    assert episode["d_xy_m"] == pytest.approx(math.hypot(trial["dx"], trial["dy"]), abs=1e-3)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["outcomes"] == {episode["result"]: 1} and written["backend"] == "sim"
    log = np.load(tmp_path / episode["log"])
    steps = episode["steps"]
    assert log["obs/drone"].shape == (steps, 29) and log["command/rover"].shape == (steps, 3)
    assert log["plant/drone_pos"].shape == (steps, 1, 3)
    assert log["plant/rover_pos"].shape == (steps, 2)


def test_an_aborted_flight_exits_with_one_line_and_is_logged(
    landing_artifact, tmp_path, monkeypatch
):
    send = SimPlant.send

    def failing(self, commands):
        if self._t == 3:
            raise RuntimeError("plant lost")
        send(self, commands)

    monkeypatch.setattr(SimPlant, "send", failing)
    with pytest.raises(SystemExit, match="^marlmpc fly: flight aborted by RuntimeError: plant"):
        fly(landing_artifact, realtime=False, log=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcomes"] == {"aborted": 1}
    log = np.load(tmp_path / summary["episodes"][0]["log"])
    assert log["start_s"].shape == (3,) and log["obs/drone"].shape == (3, 29)


def test_sim_flies_pursuit_episodes_as_the_evaluation_does(tmp_path):
    artifact = export_run(PRETRAINED / "pe_mpc_256x2", tmp_path / "pe")
    summary = fly_policy(artifact, episodes=3, seed=0, realtime=False, log=tmp_path / "log")
    run = load_run(PRETRAINED / "pe_mpc_256x2")
    env = eval_env(run.config, 3, run.level)
    results = run_episodes(env, run.config.env, learned_controller(env, run.learners), run.params)
    for i, episode in enumerate(summary["episodes"]):
        expected = next(
            (k for k in ("evader_win", "pursuer_win") if results.finals[k][i]), "timeout"
        )
        assert episode["result"] == expected, i
        assert episode["steps"] == int(results.finals["length"][i]), i


@pytest.mark.slow
def test_sim_in_the_transfer_world_lands_as_often_as_the_evaluation(tmp_path):
    name, n = "landing_mpc_robust", 6
    artifact = export_run(PRETRAINED / name, tmp_path / "art")
    summary = fly_policy(artifact, episodes=n, realtime=False, transfer=True, log=tmp_path / "l")
    report, _ = evaluate_run(PRETRAINED / name, episodes=n, seed=0, transfer=True)
    landed = summary["outcomes"].get("landed", 0)
    # Same spawns and episode draws, different per-step noise: seed noise only.
    assert abs(landed - report["table"]["landed"]) <= 2
    assert summary["transfer"]["latency_steps"] == 1


# ----------------------------------------------------------------------------- cflib backend
def test_thrust_map_is_crazyflows():
    params = Path(crazyflow.__file__).parent / "control" / "mellinger" / "params.toml"
    core = tomllib.loads(params.read_text())["cf2x_T350"]["core"]
    assert cfl.THRUST_MAX_PER_MOTOR_N == core["thrust_max"] and cfl.PWM_MAX == core["pwm_max"]
    for thrust in (0.077, 0.3, 0.4, 0.65):
        expected = force2pwm(thrust / 4, core["thrust_max"], core["pwm_max"])
        assert cfl.thrust_to_pwm(thrust) == round(expected)
        assert cfl.pwm_to_thrust(cfl.thrust_to_pwm(thrust)) == pytest.approx(thrust, abs=2e-5)
    assert cfl.thrust_to_pwm(0.0406 * 9.81) == 36252  # hover of the paper's 40.6 g drone
    # The firmware caps the setpoint at 60000 (0.659 N): the top of the landing drone's
    # thrust box (0.72 N) is out of reach.
    assert cfl.thrust_to_pwm(0.72) == cfl.FIRMWARE_MAX_THRUST == 60000
    assert cfl.pwm_to_thrust(60000) == pytest.approx(0.6592, abs=1e-4)
    assert cfl.thrust_to_pwm(-0.1) == 0


def test_setpoints_are_in_degrees_with_the_firmwares_yaw_rate_sign():
    sp = cfl.SetpointMap(yaw_time_constant_s=0.5)(np.array([0.1, -0.05, 0.0, 0.4]), 0.2)
    assert sp.roll_deg == pytest.approx(math.degrees(0.1))
    assert sp.pitch_deg == pytest.approx(math.degrees(-0.05))
    # The yaw command is 0.2 rad clockwise of the measured yaw: a clockwise rate of
    # 0.4 rad/s, which the legacy setpoint takes as positive.
    assert sp.yawrate_deg_s == pytest.approx(math.degrees(0.4))
    assert sp.thrust == cfl.thrust_to_pwm(0.4)
    wrapped = cfl.SetpointMap()(np.array([0.0, 0.0, 3.1, 0.4]), -3.1)
    assert wrapped.yawrate_deg_s == pytest.approx(math.degrees((2 * math.pi - 6.2) / 0.5))
    clipped = cfl.SetpointMap(max_yaw_rate_deg_s=30.0)(np.array([0.0, 0.0, 1.0, 0.4]), -1.0)
    assert clipped.yawrate_deg_s == -30.0


class FakeCrazyflie:
    """The parts of cflib's Crazyflie the link uses, logging every call."""

    def __init__(self):
        self.calls = []
        log = self.calls
        ns = types.SimpleNamespace
        self.commander = ns(
            send_setpoint=lambda r, p, y, t: log.append(("setpoint", r, p, y, t)),
            send_stop_setpoint=lambda: log.append(("stop",)),
            send_notify_setpoint_stop=lambda: log.append(("notify_stop",)),
        )
        self.extpos = ns(send_extpose=lambda *pose: log.append(("extpose", *pose)))
        self.supervisor = ns(send_arming_request=lambda arm: log.append(("arm", arm)))


class FakePoses:
    """A hovering drone and a resting rover, fresh until ``lost_at`` s on ``clock``."""

    def __init__(self, clock, drone_z=1.0, lost_at=math.inf, bodies=("cf", "rover")):
        self.clock, self.drone_z, self.lost_at, self.bodies = clock, drone_z, lost_at, bodies
        self.closed = False

    def latest(self):
        t = min(self.clock.t, self.lost_at)
        level = np.array([0.0, 0.0, 0.0, 1.0])
        poses = {
            "cf": Pose(np.array([0.0, 0.0, self.drone_z]), level, t, t),
            "rover": Pose(np.array([0.0, 0.0, 0.0]), level, t, t),
        }
        return {b: poses[b] for b in self.bodies}

    def close(self):
        self.closed = True


@pytest.fixture(scope="module")
def landing_env():
    return make("landing", n_worlds=1, level=1, randomize=False)


def _plant(env, clock, poses, **kw):
    cf = FakeCrazyflie()
    link = cfl.CrazyflieLink(cf)
    plant = cfl.CrazyfliePlant(env, link, poses, settle_s=0.1, clock=clock, sleep=clock.sleep, **kw)
    return cf, plant


HOVER = {"drone": [0.0, 0.0, 0.0, 0.4], "rover": [0.0, 0.0, 0.0]}


def test_cflib_lost_tracking_descends_then_stops(landing_env):
    clock = FakeClock()
    poses = FakePoses(clock, lost_at=clock.t + 2.0)  # 2 s of tracking, the settling included
    cf, plant = _plant(landing_env, clock, poses)
    flight = run_loop(FakePolicy(HOVER), plant, LoopConfig(), clock=clock, sleep=clock.sleep)
    assert flight.ended_by == "lost tracking"
    assert plant.outcome["result"] == "failsafe" and plant.outcome["reason"] == "lost tracking"
    kinds = [c[0] for c in cf.calls]
    armed = kinds.index("arm")
    assert kinds[:armed] == ["extpose"] * 6  # the settling poses (and the first reading)
    assert cf.calls[armed : armed + 2] == [("arm", True), ("setpoint", 0.0, 0.0, 0.0, 0)]
    hover = cfl.thrust_to_pwm(0.4)
    flown = [c for c in cf.calls if c[0] == "setpoint" and c[4] == hover]
    assert len(flown) == flight.ticks > 50
    descent = [c for c in cf.calls if c[0] == "setpoint" and c[4] == cfl.thrust_to_pwm(0.36)]
    assert descent == [("setpoint", 0.0, 0.0, 0.0, cfl.thrust_to_pwm(0.36))] * 50  # 1 s
    assert cf.calls[-3:] == [("stop",), ("notify_stop",), ("arm", False)]
    last_pose = max(i for i, k in enumerate(kinds) if k == "extpose")
    assert last_pose < kinds.index("stop")


def test_cflib_deadline_misses_descend(landing_env):
    clock = FakeClock()
    cf, plant = _plant(landing_env, clock, FakePoses(clock))
    policy = FakePolicy(HOVER, clock=clock, cost_s=0.013)  # two agents: 26 ms a tick
    flight = run_loop(policy, plant, LoopConfig(), clock=clock, sleep=clock.sleep)
    assert flight.ended_by == "deadline misses" and flight.ticks == 5
    assert plant.outcome["reason"] == "deadline misses"
    assert cf.calls[-3:] == [("stop",), ("notify_stop",), ("arm", False)]


def test_cflib_a_drone_at_rest_on_the_pad_has_landed_and_stops_at_once(landing_env):
    clock = FakeClock()
    pad = landing_env.cfg.pad_height
    cf, plant = _plant(landing_env, clock, FakePoses(clock, drone_z=pad + 0.005))
    flight = run_loop(FakePolicy(HOVER), plant, LoopConfig(), clock=clock, sleep=clock.sleep)
    assert flight.ticks == 0 and plant.outcome == {"result": "landed", "steps": 0}
    assert cf.calls[-3:] == [("stop",), ("notify_stop",), ("arm", False)]
    assert not any(c[0] == "setpoint" and c[4] > 0 for c in cf.calls)


def test_cflib_waits_for_tracking_and_names_the_missing_body(landing_env):
    clock = FakeClock()
    _, plant = _plant(landing_env, clock, FakePoses(clock, bodies=("cf",)))
    with pytest.raises(cfl.TrackingError, match="rover"):
        plant.start()


def test_measured_kinematics_give_the_envs_observation(landing_env):
    env = landing_env
    obs, state = env.reset(jax.random.key(4))
    step = jax.jit(env.step)
    for t in range(5):  # moving and tilting, so that every block of the observation counts
        actions = {"drone": jnp.asarray([[0.5, -0.4, 0.2, 0.3]]), "rover": jnp.full((1, 3), 0.6)}
        obs, state, *_ = step(jax.random.key(t), state, actions)
    states = state.sim.states
    m = Measured(
        drone_pos=np.asarray(states.pos[0, 0]),
        drone_quat=np.asarray(states.quat[0, 0]),
        drone_vel=np.asarray(states.vel[0, 0]),
        drone_rates=np.asarray(states.ang_vel[0, 0]),
        rover_pos=np.asarray(state.rover.pos[0]),
        rover_heading=float(state.rover.heading[0]),
        rover_body_vel=np.asarray(body_velocity(state.rover)[0]),
    )
    template = env.reset(jax.random.key(0))[1]
    got_obs, got_x0, ended = landing_reading_fn(env)(measured_landing_state(template, m))
    for agent in env.agents:
        np.testing.assert_allclose(got_obs[agent], obs[agent], atol=2e-5, err_msg=agent)
        np.testing.assert_allclose(
            got_x0[agent], env.mpc_state(state)[agent], atol=2e-5, err_msg=agent
        )
    assert not np.any(ended)


def _rotation(axis_angle):
    angle = np.linalg.norm(axis_angle)
    k = np.array(
        [
            [0, -axis_angle[2], axis_angle[1]],
            [axis_angle[2], 0, -axis_angle[0]],
            [-axis_angle[1], axis_angle[0], 0],
        ]
    ) / max(angle, 1e-12)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _quat(rot):
    w = math.sqrt(max(1 + np.trace(rot), 1e-12)) / 2
    return np.array(
        [(rot[2, 1] - rot[1, 2]) / (4 * w), (rot[0, 2] - rot[2, 0]) / (4 * w),
         (rot[1, 0] - rot[0, 1]) / (4 * w), w]
    )  # fmt: skip


def test_kinematics_differentiate_motion_capture():
    v, omega = np.array([0.3, -0.2, 0.1]), np.array([0.5, -0.3, 1.0])
    heading, v_body = 0.7, np.array([0.2, 0.1])
    c, s = math.cos(heading), math.sin(heading)
    v_rover = np.array([c * v_body[0] - s * v_body[1], s * v_body[0] + c * v_body[1]])
    kin = Kinematics("cf", "rover")
    r0 = _rotation(np.array([0.1, 0.2, 0.3]))
    for i in range(40):
        t = 0.01 * i
        rover_q = np.array([0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)])
        m = kin.update(
            {
                "cf": Pose(v * t, _quat(r0 @ _rotation(omega * t)), t, t),
                "rover": Pose(np.append(v_rover * t, 0.0), rover_q, t, t),
            }
        )
    np.testing.assert_allclose(m.drone_vel, v, atol=1e-6)
    np.testing.assert_allclose(m.drone_rates, omega, atol=1e-5)
    np.testing.assert_allclose(m.rover_body_vel, [*v_body, 0.0], atol=1e-6)
    assert m.rover_heading == pytest.approx(heading)


def test_udp_pose_source_receives_poses_and_drops_garbage():
    source = UdpPoseSource(0, "127.0.0.1")
    try:
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sender.sendto(b"not json", ("127.0.0.1", source.port))
        pose = {"body": "cf", "pos": [0.1, 0.2, 0.3], "quat": [0, 0, 0, 2], "t": 5.0}
        sender.sendto(json.dumps([pose]).encode(), ("127.0.0.1", source.port))
        sender.close()
        deadline = time.perf_counter() + 2.0
        while "cf" not in source.latest() and time.perf_counter() < deadline:
            time.sleep(0.01)
        got = source.latest()["cf"]
        np.testing.assert_allclose(got.pos, [0.1, 0.2, 0.3])
        np.testing.assert_allclose(got.quat, [0, 0, 0, 1])
        assert got.captured_s == 5.0 and source.errors == 1
    finally:
        source.close()


def test_without_cflib_the_error_names_the_extra(monkeypatch, landing_artifact, tmp_path):
    monkeypatch.setitem(sys.modules, "cflib", None)
    with pytest.raises(cfl.CflibMissing, match=r"pip install 'marlmpc\[cflib\]'"):
        cfl.open_crazyflie("radio://0/80/2M/E7E7E7E7E7")
    with pytest.raises(SystemExit, match=r"^marlmpc fly: .*marlmpc\[cflib\]"):
        fly(landing_artifact, backend="cflib", mocap_port=0, log=tmp_path)


def test_a_link_that_does_not_open_raises_naming_the_uri(monkeypatch):
    class SyncCrazyflie:
        def __init__(self, uri, cf=None):
            self.cf = cf

        def open_link(self):
            raise Exception("Cannot find a Crazyradio Dongle")

    modules = {
        "cflib": types.ModuleType("cflib"),
        "cflib.crtp": types.SimpleNamespace(init_drivers=lambda: None),
        "cflib.crazyflie": types.SimpleNamespace(Crazyflie=lambda rw_cache=None: object()),
        "cflib.crazyflie.syncCrazyflie": types.SimpleNamespace(SyncCrazyflie=SyncCrazyflie),
    }
    modules["cflib"].crtp = modules["cflib.crtp"]
    modules["cflib"].crazyflie = modules["cflib.crazyflie"]
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    with pytest.raises(cfl.LinkError, match=r"radio://0/80/2M/E7E7E7E7E7: Cannot find"):
        cfl.open_crazyflie("radio://0/80/2M/E7E7E7E7E7")


# ----------------------------------------------------------------------------- command line
def _card_copy(artifact, tmp_path, **changes):
    out = tmp_path / "copy"
    out.mkdir()
    card = json.loads((artifact / "model_card.json").read_text())
    card.update(changes)
    (out / "model_card.json").write_text(json.dumps(card))
    for entry in card["groups"].values():
        (out / entry["program"]).write_bytes((artifact / entry["program"]).read_bytes())
    return out


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"backend": "ros"}, "unknown backend 'ros'; backends: sim, cflib"),
        ({"episodes": 0}, "--episodes must be at least 1, got 0"),
        ({"backend": "cflib", "episodes": 2}, "one episode per call"),
        ({"backend": "cflib", "transfer": True}, "simulated transfer world"),
        ({"backend": "cflib", "realtime": False}, "real time only"),
        ({"backend": "cflib", "rate": 25.0}, "acts at 50 Hz"),
    ],
)
def test_bad_options_exit_with_one_line(landing_artifact, tmp_path, kwargs, message):
    with pytest.raises(SystemExit, match=f"^marlmpc fly: .*{message}") as err:
        fly(landing_artifact, log=tmp_path, **kwargs)
    assert "\n" not in str(err.value)


def test_a_missing_artifact_or_a_wrong_env_exits_with_one_line(landing_artifact, tmp_path):
    with pytest.raises(SystemExit, match=r"^marlmpc fly: .*nowhere is not an exported policy"):
        fly(tmp_path / "nowhere")
    foreign = _card_copy(landing_artifact, tmp_path, env="no_such_env")
    with pytest.raises(SystemExit, match="^marlmpc fly: unknown environment 'no_such_env'"):
        fly(foreign, log=tmp_path / "log")


def test_pursuit_has_no_transfer_world_and_no_crazyflie_backend(landing_artifact, tmp_path):
    pursuit = _card_copy(landing_artifact, tmp_path, env="pursuit_evasion")
    with pytest.raises(SystemExit, match="transfer world is defined for landing"):
        fly(pursuit, transfer=True, log=tmp_path / "log")
    with pytest.raises(SystemExit, match="cflib backend flies the landing task's drone"):
        fly(pursuit, backend="cflib", log=tmp_path / "log")
