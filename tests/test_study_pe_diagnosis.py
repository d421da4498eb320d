"""The pure analysis functions of ``studies/pe_diagnosis.py`` on crafted arrays (no policy
is evaluated)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from marlmpc.policies.mpc_actor import COST_GROUPS
from marlmpc.policies.mpc_cost import DEFAULT_COSTS, build_layout

_PATH = Path(__file__).resolve().parents[1] / "studies" / "pe_diagnosis.py"
_SPEC = importlib.util.spec_from_file_location("pe_diagnosis", _PATH)
diag = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(diag)

LOW, HIGH = np.array([-0.2, -0.2, -0.1, 0.2]), np.array([0.2, 0.2, 0.1, 0.6])


def test_output_names_follow_the_published_layouts():
    stagewise = build_layout(DEFAULT_COSTS["quadrotor"], 12, 4, 2, LOW, HIGH)
    names = diag.output_names(stagewise, COST_GROUPS["quadrotor"])
    assert len(names) == stagewise.n_params == 88
    assert len(set(names)) == 88
    assert names[0] == "position_xy.ref.px.k0"
    assert names[stagewise.ref_index_N[8]] == "velocity_z.ref.vz.N"
    assert names[stagewise.w_index[1, 15]] == "controls.w.u_thrust.k1"
    shared = build_layout(DEFAULT_COSTS["quadrotor_shared"], 12, 4, 2, LOW, HIGH)
    names = diag.output_names(shared, COST_GROUPS["quadrotor"])
    assert len(names) == 32 and all(n.endswith(".shared") for n in names)


def test_bound_shares_count_active_steps_within_one_percent_of_either_end():
    names = ["a.ref.px.k0", "a.ref.py.k0", "b.w.vx.k0"]
    s = np.array([[[0.005, 0.5, 0.995], [0.5, 0.5, 0.5]], [[0.5, 0.011, 0.99], [0.0, 1.0, 0.0]]])
    s = s[:, None]  # (T=2, W=1, A=2, P=3)
    active = np.array([[[True, True]], [[True, False]]])  # the last agent-step does not count
    out = diag.bound_shares(s, active, names)
    assert out["agent_steps"] == 3
    assert out["outputs"]["a.ref.px.k0"] == {"low": pytest.approx(1 / 3), "high": 0.0}
    assert out["outputs"]["a.ref.py.k0"] == {"low": 0.0, "high": 0.0}
    assert out["outputs"]["b.w.vx.k0"]["high"] == pytest.approx(2 / 3)
    assert out["groups"]["a.ref"] == {"mean": pytest.approx(1 / 6), "any": pytest.approx(1 / 3)}
    assert out["groups"]["b.w"] == {"mean": pytest.approx(2 / 3), "any": pytest.approx(2 / 3)}


def test_edge_shares_of_actions():
    mean = np.array([[-1.0, 0.0, 0.995, 0.98], [-0.98, 1.0, 0.0, 0.0]])[:, None, None]
    out = diag.edge_shares(mean, np.ones((2, 1, 1), bool))
    assert out["roll"] == {"low": 0.5, "high": 0.0}
    assert out["pitch"] == {"low": 0.0, "high": 0.5}
    assert out["yaw"]["high"] == 0.5 and out["thrust"] == {"low": 0.0, "high": 0.0}


def test_mean_accelerations_of_a_constant_acceleration():
    vel = np.linspace(0.0, 0.1, 6)[:, None] * np.array([3.0, 4.0, -2.0])
    out = diag.mean_accelerations(vel, 0.1)
    assert out == pytest.approx({"a_xy": 5.0, "a_z": -2.0, "a_xy_end": 5.0, "a_z_end": -2.0})


def _episodes():
    """Two worlds over T = 4 steps: world 0 loses (evader 0 captured at step 1, evader 1
    hits the boundary at step 2), world 1 wins at step 2 with both evaders alive."""
    live = np.array([[1, 1], [1, 1], [1, 1], [0, 0]], bool)
    alive = np.ones((4, 2, 2), bool)
    alive[2:, 0, 0] = False
    death = np.zeros((4, 2, 2, 3), bool)
    death[1, 0, 0, 0] = True
    death[2, 0, 1, 2] = True
    done = np.zeros((4, 2), bool)
    done[2] = True
    win, lost = np.zeros((4, 2), bool), np.zeros((4, 2), bool)
    win[2, 1], lost[2, 0] = True, True
    return live, alive, death, done, win, lost


def test_fates_outcomes_and_groups():
    live, alive, death, done, win, lost = _episodes()
    fate, end = diag.evader_fates(live, alive, death)
    assert fate.tolist() == [[1, 3], [0, 0]]
    assert end.tolist() == [[1, 2], [2, 2]]
    outcome = diag.episode_outcomes(live, done, win, lost)
    assert outcome.tolist() == ["lost", "won"]
    groups = diag.groups_of(outcome, fate)
    assert groups["won"].tolist() == [[False, False], [True, True]]
    assert groups["captured"].tolist() == [[True, False], [False, False]]
    assert groups["survived"].tolist() == [[False, False], [True, True]]


def test_prediction_errors_compare_the_plan_with_the_flown_state():
    T, W, A = 4, 1, 1
    flown = np.zeros((T, W, A, 6))
    flown[..., 3] = np.arange(T)[:, None, None]  # vx after step t: t
    pred = np.zeros((T, W, A, 2, 6))
    pred[..., 0, 3] = flown[..., 3]  # one step ahead: exact velocity...
    pred[..., 0, 0] = 0.1  # ... 0.1 m off in x
    pred[..., 1, 3] = flown[..., 3] + 1.5  # two steps ahead: vx of step t + 1, 0.5 m/s high
    active = np.ones((T, W, A), bool)
    active[3] = False
    end = np.array([[2]])
    out = diag.prediction_errors(pred, flown, active, end, {"all": np.ones((W, A), bool)}, 2)
    one = out["ahead_1"]["all.all"]
    assert one["pos"]["n"] == 3 and one["pos"]["mean"] == pytest.approx(0.1)
    assert one["vel"]["max"] == pytest.approx(0.0)
    assert out["ahead_1"]["all.final"]["pos"]["n"] == 2
    two = out["ahead_2"]["all.all"]
    assert two["vel"]["n"] == 2 and two["vel"]["mean"] == pytest.approx(0.5)
    assert two["vel_bias"] == pytest.approx([0.5, 0.0, 0.0])


def test_solver_stats_histogram_and_nonconvergence():
    iterations = np.array([3, 5, 5, 30])[:, None, None]
    converged = np.array([True, True, True, False])[:, None, None]
    active = np.ones((4, 1, 1), bool)
    out = diag.solver_stats(iterations, converged, active, np.array([[3]]), {"g": active[0]}, 30, 2)
    assert out["g.all"]["n"] == 4 and out["g.all"]["mean_iterations"] == pytest.approx(10.75)
    assert out["g.all"]["nonconverged"] == 0.25
    hist = out["g.all"]["histogram"]
    assert len(hist) == 31 and hist[5] == 0.5 and hist[30] == 0.25
    assert out["g.final"]["n"] == 2 and out["g.final"]["nonconverged"] == 0.5


def test_win_table_and_side_by_side():
    row = dict(captures=1, evader_collisions=0, boundary=2, timeout=0)
    tables = {
        "mpc": {"scale_1": {"evader_win_rate": 0.9, **row}, "x": {"evader_win_rate": 0.8, **row}}
    }
    out = diag.win_table(tables)["mpc"]
    assert out["scale_1"]["points_lost"] == 0.0
    assert out["x"]["points_lost"] == pytest.approx(10.0) and out["x"]["boundary"] == 2
    rows = diag.side_by_side({"a": 1.0, "b": "[0, 1]"}, {"a": 2.0, "c": 3})
    assert rows == [("a", "1.000", "2.000"), ("b", "[0, 1]", "-"), ("c", "-", "3")]
