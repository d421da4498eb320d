"""The evaluation and figure commands on a small run directory (an untrained checkpoint
written by MAPPO's own checkpoint code), and the figures' panels."""

import csv
import dataclasses
import json

import imageio.v3 as iio
import numpy as np
import pytest

from marlmpc import cli
from marlmpc.eval.runs import load_run
from marlmpc.mappo import checkpoint, run
from marlmpc.mappo.config import TrainConfig, override
from marlmpc.mappo.trainer import MAPPO
from marlmpc.viz.curves import level_advances, success_levels_figure, training_curves_figure
from marlmpc.viz.sweep_plot import compare_figure, sweep_figure
from marlmpc.viz.trajectories import episode_figure, trials_figure


def _config(name, env="landing"):
    return override(
        TrainConfig(),
        {
            "name": name,
            "env": env,
            "total_world_steps": 64,
            "env_kwargs": {"episode_seconds": 1.0},  # 50-step episodes keep the test short
            "ppo": {"n_worlds": 4, "rollout_length": 8, "minibatches": 2},
            "actor": {"hidden": [16]},
            "critic": {"hidden": [16]},
        },
    )


def _metrics_rows(n=12):
    levels = [1] * 4 + [2] * 4 + [3] * 4
    next_levels = levels[1:] + levels[-1:]  # the level each iteration's block leaves the run at
    return [
        {
            "iteration": i + 1,
            "world_steps": 32 * (i + 1),
            "iteration_s": 0.5,
            "episodes": 0 if i == 0 else 3,
            "success_rate": min(1.0, 0.1 * i),
            "episode_return": float(i),
            "level": levels[i],
            "next_level": next_levels[i],
        }
        for i in range(n)
    ]


def _write_metrics(directory, rows):
    with (directory / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    config = _config("tiny")
    directory = run.prepare_run_dir(config, tmp_path_factory.mktemp("runs"))
    state = MAPPO(run.make_env(config), config).init()
    checkpoint.save(directory, state, {"iteration": 2, "world_steps": 64, "level": 1})
    _write_metrics(directory, _metrics_rows())
    return directory


def test_a_run_directory_without_checkpoint_gives_a_clear_error(tmp_path):
    directory = run.prepare_run_dir(_config("fresh"), tmp_path)
    with pytest.raises(FileNotFoundError, match="has no checkpoint .*checkpoint.npz"):
        load_run(directory)
    with pytest.raises(SystemExit, match=f"{directory}.*no checkpoint"):
        cli.main(["eval", str(directory)])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_run(tmp_path / "missing")


def test_eval_command_writes_the_table_json(run_dir, capsys):
    out = run_dir / "eval" / "e.json"
    cli.main(["eval", str(run_dir), "--episodes", "4", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["episodes"] == 4 and report["level"] == 1 and report["env"] == "landing"
    table = report["table"]
    assert len(table["trials"]) == 4
    assert table["landed"] + table["crashed"] + table["out_of_bounds"] + table["timeout"] == 4
    assert "Success Rate:" in capsys.readouterr().out
    # Beside the aggregate table, one row per episode (the same trials, in words too).
    rows = report["per_episode"]
    assert [r["episode"] for r in rows] == [1, 2, 3, 4]
    assert [r["d"] for r in rows] == [t["d"] for t in table["trials"]]
    assert all(r["length"] > 0 and r["description"] for r in rows)
    assert all("drone_return" in r and "rover_return" in r for r in rows)


def test_eval_transfer_runs_the_perturbed_world_and_says_so(run_dir, capsys):
    cli.main(["eval", str(run_dir), "--episodes", "4", "--transfer"])
    report = json.loads((run_dir / "eval" / "eval_level1_seed0_transfer.json").read_text())
    assert report["transfer"]["mass_error"] == 0.1 and report["transfer"]["latency_steps"] == 1
    assert len(report["table"]["trials"]) == 4
    assert "transfer world" in capsys.readouterr().out
    # One perturbation alone (studies/transfer_causes.py): the report names that world.
    from marlmpc.envs.landing.transfer import NONE
    from marlmpc.eval.evaluate import evaluate_run

    late = dataclasses.replace(NONE, latency_steps=1)
    alone, _ = evaluate_run(run_dir, episodes=4, transfer=late)
    assert alone["transfer"] == dataclasses.asdict(late)
    with pytest.raises(TypeError, match="a bool or a TransferConfig"):
        evaluate_run(run_dir, episodes=4, transfer="yes")


def test_trajectories_and_bench_commands_write_their_files(run_dir, capsys):
    png = run_dir / "eval" / "traj.png"
    cli.main(["trajectories", str(run_dir), "--trials", "5", "--out", str(png)])
    assert png.stat().st_size > 10_000
    bench = run_dir / "eval" / "bench.json"
    cli.main(["bench", "inference", str(run_dir), "--repeats", "5", "--out", str(bench)])
    rows = json.loads(bench.read_text())
    assert [r["group"] for r in rows] == ["drone", "rover"]
    assert rows[0]["actor"] == "16x1" and rows[0]["inference_ms_mean"] > 0
    assert rows[0]["train_h"] == pytest.approx(12 * 0.5 / 3600)
    assert "[16x1 / 16x1]" in capsys.readouterr().out


def test_plot_command_draws_figure_3_and_7(run_dir):
    cli.main(["plot", str(run_dir), "--out", str(run_dir / "plots")])
    for name in ("training_curves.png", "success_rate.png"):
        assert (run_dir / "plots" / name).stat().st_size > 10_000
    rows = run.read_metrics(run_dir)
    fig3 = training_curves_figure({"a": rows, "b": rows})
    assert len(fig3.axes) == 3
    assert [len(ax.get_lines()) for ax in fig3.axes] == [2, 2, 2]
    np.testing.assert_array_equal(level_advances(rows), [128, 256])  # the promoting blocks' ends
    # A run that stopped on reaching level 2 (its last iteration trained level 1) shows level 2.
    fig3 = training_curves_figure({"a": rows[:4], "seeds": [rows[:4], rows]})
    assert fig3.axes[2].get_lines()[0].get_ydata()[-1] == 2
    band = fig3.axes[2].get_lines()[1].get_ydata()
    assert band[3] == 2 and band[-1] == 2.5  # the stopped seed is held at level 2
    fig7 = success_levels_figure({"a": rows})
    # raw + smoothed line and one dashed line per level advance
    assert len(fig7.axes) == 1 and len(fig7.axes[0].get_lines()) == 2 + 2


def test_plot_level_draws_a_levels_blocks_and_the_runs_evaluations(tmp_path):
    from marlmpc.viz.curves import level_blocks, level_figure, steps_at_level

    # Levels 1, 2, 3 for 4 iterations of 32 world-steps each; a block's rate is logged on
    # the iteration that ends it, the advancing block's on the old level's last one.
    rates = [-1.0, -1.0, 0.5, 0.72, 0.72, 0.72, 0.6, 0.8, 0.8, 0.8, 0.8, 0.9]
    rows = [dict(r, last_block_success_rate=x) for r, x in zip(_metrics_rows(), rates, strict=True)]
    ends, values = level_blocks(rows, 2)
    np.testing.assert_array_equal(ends, [96, 128])  # world-steps trained at level 2
    np.testing.assert_allclose(values, [0.6, 0.8])
    assert steps_at_level(rows, 2, 160) == 32 and steps_at_level(rows, 2, 10) == 0
    fig = level_figure({"a": (rows, [(32.0, 0.9), (0.0, 0.7)]), "b": (rows[:4], [])}, 2)
    assert len(fig.axes[0].get_lines()) == 2  # a's blocks and evaluations; b never got there
    # The step axis is in millions of world-steps.
    np.testing.assert_allclose(fig.axes[0].get_lines()[1].get_xdata(), [0.0, 32e-6])

    directory = run.prepare_run_dir(_config("lvl"), tmp_path / "runs")
    _write_metrics(directory, rows)

    def record(name, **fields):
        path = tmp_path / name
        base = {"run": "runs/snap/lvl_160", "level": 2, "world_steps": 160}
        path.write_text(json.dumps({**base, "table": {"landing_rate": 0.9}, **fields}))
        return str(path)

    out = tmp_path / "plots"
    cli.main(
        ["plot", str(directory), "--level", "2", "--evals", record("a.json"), "--out", str(out)]
    )
    assert (out / "level2.png").stat().st_size > 10_000
    bad = {
        "of a run not plotted": (record("b.json", run="runs/other"), "none of the runs plotted"),
        "at another level": (record("c.json", level=3), "evaluated level 3, not level 2"),
        "randomized": (record("d.json", randomize=True), "randomized or transfer"),
        "past the metrics": (record("e.json", world_steps=10**6), "past the end"),
        "of another task": (record("f.json", table={"evader_win_rate": 0.5}), "no 'landing_rate'"),
    }
    (tmp_path / "g.json").write_text("{not json")
    bad["corrupt"] = (str(tmp_path / "g.json"), "invalid JSON")
    for path, message in bad.values():
        with pytest.raises(SystemExit, match=message):
            cli.main(["plot", str(directory), "--level", "2", "--evals", path, "--out", str(out)])
    with pytest.raises(SystemExit, match="--evals needs --level"):
        cli.main(["plot", str(directory), "--evals", record("a.json"), "--out", str(out)])


def test_sweep_figures_have_the_paper_panels():
    masses = [30.6, 32.6, 34.6]
    a = {"masses_g": masses, "win_rate": np.full((3, 3), 0.8).tolist()}
    b = {"masses_g": masses, "win_rate": np.eye(3).tolist()}
    assert len(sweep_figure(a).axes) == 2  # heatmap + colorbar
    fig = compare_figure(a, b, "MPC", "MLP")
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["MPC", "MLP", "MPC − MLP"]
    diff = fig.axes[2].collections[0].get_array().reshape(3, 3)
    np.testing.assert_allclose(diff, 0.8 - np.eye(3))
    with pytest.raises(ValueError, match="different mass grids"):
        compare_figure(a, {"masses_g": [1.0], "win_rate": [[0.0]]}, "A", "B")


def test_sweep_compare_command_uses_the_runs_saved_sweeps(tmp_path, capsys):
    from marlmpc.eval.sweep import write_sweep

    masses = [30.6, 32.6]
    for name, rate in (("a", 0.9), ("b", 0.4)):
        sweep = {"masses_g": masses, "episodes": 5, "win_rate": np.full((2, 2), rate).tolist()}
        sweep |= {"pursuer_win_rate": np.zeros((2, 2)).tolist(), "timeout_rate": sweep["win_rate"]}
        write_sweep(sweep, tmp_path / name / "eval")
    out = tmp_path / "cmp.png"
    cli.main(
        ["sweep-mass", "--compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]
    )
    assert out.stat().st_size > 10_000 and str(out) in capsys.readouterr().out
    with pytest.raises(SystemExit, match="needs two run directories"):
        cli.main(["sweep-mass", "--compare", str(tmp_path / "a")])


def test_trajectory_figures_have_the_paper_panels():
    t, w = 30, 2
    trace = np.cumsum(np.ones((t, w, 4, 3)) * 0.01, axis=0)
    inside = np.ones((t, w), bool)
    inside[20:, 1] = False
    names = ("e0", "e1", "p0", "p1")
    assert len(episode_figure(trace, inside, names).axes) == 4  # x, y, z curves + 3D
    fig = trials_figure(trace[:, :, :2], inside, np.array([True, False]), trials=2)
    assert len(fig.axes) == 1
    lines = fig.axes[0].get_lines()
    assert [ln.get_linestyle() for ln in lines] == ["-", "--", "-", "--"]
    assert len(lines[2].get_data_3d()[0]) == 20  # only the first episode of world 1


def _needs_gl():
    from marlmpc.viz.render import gl_available

    if not gl_available():
        pytest.skip("MuJoCo offscreen GL unavailable (install libegl-mesa0, or set MUJOCO_GL)")


def test_render_writes_the_video_frames_and_a_still(tmp_path):
    _needs_gl()
    from marlmpc.viz.render import render_episode

    poses = np.zeros((5, 2, 7))
    poses[..., 6] = 1.0
    poses[:, 0, :3] = [[0.0, 0.0, 1.0 - 0.1 * i] for i in range(5)]
    out = tmp_path / "ep.mp4"
    frames = render_episode(poses, 1, out, rover=True, every=2, width=160, height=96)
    assert frames == 3  # steps 0, 2, 4
    video = iio.imread(out)
    assert video.shape == (3, 96, 160, 3)
    still = iio.imread(out.with_suffix(".png"))
    assert still.shape == (96, 160, 3) and still.std() > 1.0
    with pytest.raises(ValueError, match="poses must be"):
        render_episode(np.zeros((0, 1, 7)), 1, out)


def test_render_command_renders_an_evaluation_episode(run_dir, capsys, recwarn):
    _needs_gl()
    out = run_dir / "eval" / "ep.mp4"
    argv = ["render", str(run_dir), "--out", str(out), "--max-seconds", "0.1"]
    cli.main(argv + ["--every", "2", "--width", "128", "--height", "96"])
    # The video encoder's subprocess is no fork of JAX's threads to warn about.
    assert not [w for w in recwarn if "os.fork()" in str(w.message)]
    assert iio.imread(out).shape == (3, 96, 128, 3)  # steps 0, 2, 4 of the first 5
    assert out.with_suffix(".png").stat().st_size > 1_000
    assert "(3 frames)" in capsys.readouterr().out


def test_report_gathers_tables_and_embedded_figures(run_dir, monkeypatch):
    from marlmpc.cli.tasks import run_report
    from marlmpc.viz import figures
    from marlmpc.viz.figures import save

    masses = [30.6, 32.6]
    save(
        sweep_figure({"masses_g": masses, "win_rate": [[0.1, 0.2], [0.3, 0.4]]}),
        run_dir / "eval" / "mass_sweep.png",
    )
    saved = {}

    def keep(fig, path, *args, **kwargs):
        saved[path.name] = fig
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(figures, "save", keep)
    md, page = run_report([run_dir], run_dir / "report", episodes=4, seed=0, repeats=3)
    # The trajectory figure draws the table's 4 episodes, each once.
    lines = saved["tiny_trajectories.png"].axes[0].get_lines()
    assert [ln.get_linestyle() for ln in lines].count("-") == 4
    record = json.loads((run_dir / "report" / "tiny_eval.json").read_text())
    assert len(record["per_episode"]) == 4
    text = md.read_text()
    assert "tiny: trajectories of episodes 1-4 of 4" in text
    assert "## Training curves" in text and "Success Rate:" in text and "Inference Time" in text
    assert text.count("![") == 4  # two training-curve figures, trajectories, the sweep
    assert "](tiny_mass_sweep.png)" in text  # copied: the report folder is self-contained
    html = page.read_text()
    assert html.count("data:image/png;base64,") == 4 and "<table>" in html


def test_seeds_of_one_setting_plot_as_one_band(tmp_path):
    from marlmpc.cli.tasks import group_seeds
    from marlmpc.viz.curves import seed_band

    dirs = []
    # Seed 1 was told to stop at level 5: when a run stops is not its setting.
    # Seed 2 names an MPC setting (its Hessian mode, the same matrix in every mode) that an
    # MLP does not read: the same setting.
    for name, seed, stop, hidden, mean, more in [
        ("m_s0", 0, None, [16], "linear", {}),
        ("m_s1", 1, 5, [16], "linear", {}),
        ("w_s0", 0, None, [32], "linear", {}),
        ("t_s0", 0, None, [32], "tanh", {}),
        ("m_s2", 2, None, [16], "linear", {"mpc_hessian": "forward", "drone_mass": 0.03}),
    ]:
        actor = {"hidden": hidden, "mlp_mean": mean, **more}
        config = override(_config(name), {"seed": seed, "stop_level": stop, "actor": actor})
        dirs.append(run.prepare_run_dir(config, tmp_path))
    groups = group_seeds(dirs)
    assert groups == {
        "MLP 16x1/16x1": [*dirs[:2], dirs[4]],
        "MLP 32x1/16x1": [dirs[2]],
        "MLP 32x1/16x1 tanh": [dirs[3]],
    }
    mpc = [
        run.prepare_run_dir(
            override(_config(f"p_s{i}"), {"seed": i, "actor": {"kind": "mpc", **actor}}), tmp_path
        )
        for i, actor in enumerate([{}, {"mpc_hessian": "forward"}, {"mpc_horizon": 3}])
    ]
    assert list(group_seeds(mpc).values()) == [mpc[:2], mpc[2:]]  # the horizon is a setting
    short = _metrics_rows(8)
    other = [{**r, "success_rate": 1.0 - r["success_rate"]} for r in _metrics_rows()]
    steps, mean, lo, hi = seed_band([short, other], "success_rate")
    assert len(steps) == 12
    # Iteration 1 had no episode: the rate counts as 0 until one ends.
    np.testing.assert_allclose(lo[:3], [0.0, 0.1, 0.2])
    np.testing.assert_allclose(hi[:3], [0.0, 0.9, 0.8])
    np.testing.assert_allclose(mean[8:], [0.2, 0.1, 0.0, 0.0], atol=1e-12)  # one seed left
    fig = training_curves_figure({"two seeds": [short, other], "one": short})
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 2, 2]
    assert all(len(ax.collections) == 1 for ax in fig.axes)  # one band per panel
