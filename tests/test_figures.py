"""Figures drawn from stored runs (esm_lite.figures, esm_lite.methods): curves on one step
grid, every figure from data, the method registry, behaviour-goal statistics."""
import csv
import json
import shutil

import numpy as np
import pytest

from esm_lite.config import TrainConfig
from esm_lite.figures import fig3
from esm_lite.methods import method, style
from esm_lite.runs import COLUMNS, MAZE_COLUMNS, SUCCESSOR_COLUMNS


def fake_fig2_data(root, methods=("uvfa-her", "successor-esm"), seeds=3):
    """progress.csv files whose epochs end at different env-step counts per seed."""
    for m, name in enumerate(methods):
        for seed in range(seeds):
            folder = root / "fig2" / "point-medium" / name / f"seed{seed}"
            folder.mkdir(parents=True)
            steps = np.cumsum(np.full(6, 1000 + 100 * seed))
            extra = MAZE_COLUMNS + (SUCCESSOR_COLUMNS if name.startswith("successor-") else [])
            with open(folder / "progress.csv", "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=COLUMNS + extra, extrasaction="ignore")
                writer.writeheader()
                for i, s in enumerate(steps):
                    writer.writerow({**{c: 0 for c in COLUMNS + extra}, "epoch": i + 1, "env_steps": s,
                                     "test_success": float(i >= 3 - m), "behavior_success": 0.5,
                                     "farthest_cell": i, "cells_visited": i / 10, "psi_rank": 1 + i / 10})


def test_curves_are_read_on_one_step_grid(tmp_path):
    from esm_lite.figures import curves_on_step_grid, steps_to
    fake_fig2_data(tmp_path)
    curves = curves_on_step_grid(tmp_path / "fig2" / "point-medium", points=11)
    steps_her, values_her, n = curves["uvfa-her"]
    assert n == 3 and values_her.shape == (3, 11)
    np.testing.assert_array_equal(steps_her, curves["successor-esm"][0])
    assert steps_her[0] == 1200 and steps_her[-1] == 6000  # latest first evaluation, earliest last one
    # seed 2 evaluates at 1200, 2400, ...: its success (from epoch 4, 4800 steps) is not seen before 4800
    assert values_her[2, steps_her < 4800].max() == 0.0 and values_her[2, -1] == 1.0
    assert steps_to(*curves["successor-esm"][:2], 0.5) < steps_to(*curves["uvfa-her"][:2], 0.5)


@pytest.mark.parametrize("name", ["fig2", "fig4", "fig2-explore", "psi-rank"])
def test_fig2_and_fig4_are_drawn_from_data(tmp_path, name):
    from esm_lite.cli import main
    fake_fig2_data(tmp_path)
    out = tmp_path / f"{name}.png"
    assert main(["figure", name, "--task", "point-medium", "--data", str(tmp_path), "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    assert main(["figure", name, "--task", "point-large", "--data", str(tmp_path), "--out", str(out)]) == 2


def test_fig2_titles_name_the_exploration_noise_of_the_runs(tmp_path):
    from esm_lite.figures import exploration_noise, fig2
    fake_fig2_data(tmp_path)
    folder = tmp_path / "fig2" / "point-medium"
    assert exploration_noise(folder) == "exploration noise not recorded"  # no config.json at all
    runs = sorted(folder.glob("*/seed*"))  # successor-esm's 3, then uvfa-her's 3
    for i, run in enumerate(runs):  # one run stored before --noise-beta existed: white
        settings = {"steps": 6000} if i == 0 else {"steps": 6000, "noise_beta": 1.0}
        (run / "config.json").write_text(json.dumps({"settings": settings}))
    assert exploration_noise(folder) == "exploration noise: pink (5 runs), white (1 run)"
    assert exploration_noise(folder, ["uvfa-her"]) == "pink exploration noise"  # only a panel's methods
    (runs[0] / "config.json").write_text(json.dumps({"settings": {"steps": 6000, "noise_beta": 1.0}}))
    assert exploration_noise(folder) == "pink exploration noise"
    fig = fig2(data=tmp_path, task="point-medium")
    assert "pink exploration noise" in fig.axes[0].get_title()


def test_trailing_mean_averages_each_row_over_its_last_points():
    from esm_lite.figures import trailing_mean
    values = np.array([[0.0, 1.0, 2.0, 3.0, 4.0], [1.0, 1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(trailing_mean(values, 2), [[0.0, 0.5, 1.5, 2.5, 3.5], [1, 1, 1, 1, 1]])
    np.testing.assert_array_equal(trailing_mean(values, 1), values)
    gaps = np.array([[np.nan, np.nan, 0.2, 0.4]])  # a run resumed from before the column existed
    np.testing.assert_allclose(trailing_mean(gaps, 2), [[np.nan, np.nan, 0.2, 0.3]])


def test_fetch_explore_draws_how_often_the_block_moved(tmp_path):
    from esm_lite.figures import fetch_explore
    # ESM stored with two minibatches (push's setting before its one-minibatch default) is still the paper's ESM;
    # a variant of another setting (successor-esm_k=8) is not
    shares = {"uvfa-her": 0.02, "uvfa-omega": 0.2, "successor-esm_successor_batches=2": 0.1, "successor-esm_k=8": 0.1}
    fake_fetch_runs(tmp_path, dict.fromkeys(shares, 20_000),
                    moved=lambda name, i: shares[name] * (i % 2) * 2)  # alternating 0 and 2 x share
    fig = fetch_explore(data=tmp_path)
    ax = fig.axes[0]
    assert ax.get_ylim()[0] < 0 < 0.2 < ax.get_ylim()[1] < 1  # from 0, scaled to the data
    omega = [line for line in ax.get_lines() if "OMEGA" in line.get_label()][0]
    assert abs(omega.get_ydata()[-1] - 0.2) < 0.03  # the 5,000-step mean of 0, 0.4, 0, 0.4, ...
    assert "3 seeds" in ax.get_title()
    labels = [line.get_label() for line in ax.get_lines()]
    assert any("ESM (successor) [successor_batches=2]" in label for label in labels)
    assert not any("k=8" in label for label in labels)
    with pytest.raises(FileNotFoundError):
        fetch_explore(data=tmp_path / "none")


def write_runs(root, task, critic, seeds, steps, figure="fig3"):
    for seed in range(seeds):
        folder = root / figure / task / critic / f"seed{seed}"
        folder.mkdir(parents=True)
        with open(folder / "progress.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            for i, s in enumerate(steps, 1):
                writer.writerow({c: 0.1 * seed for c in COLUMNS} | {"epoch": i, "env_steps": s})


def test_fig3_draws_seeds_and_budget_from_data(tmp_path):
    for task in ("fetch-push", "fetch-pick-place"):
        for critic in ("uvfa-her", "successor-her"):
            write_runs(tmp_path, task, critic, 3, [1000, 2000, 3000])
    fig = fig3(data=tmp_path)
    text = " ".join([ax.get_title() for ax in fig.axes] + [t.get_text() for ax in fig.axes
                                                             for t in ax.get_legend().get_texts()])
    assert "3 seeds" in text and "3,000" in text
    with pytest.raises(FileNotFoundError, match="no Fig. 3 runs"):
        fig3(data=tmp_path / "empty")


def test_the_matched_fig3_reads_its_own_folder(tmp_path):
    from esm_lite.cli import main

    for critic in ("uvfa-her_clip_uvfa=1", "successor-her_successor_batches=1"):
        write_runs(tmp_path, "fetch-push", critic, 2, [1000, 2000], figure="fig3-matched")
    with pytest.raises(FileNotFoundError, match="reproduce fig3-matched"):
        fig3(data=tmp_path / "none", matched=True)
    fig = fig3(data=tmp_path, matched=True)
    assert "same gradient bound" in fig._suptitle.get_text()
    assert len(fig.axes) == 1 and len(fig.axes[0].get_legend().get_texts()) == 2
    out = tmp_path / "m.png"
    assert main(["figure", "fig3-matched", "--task", "fetch-push", "--data", str(tmp_path), "--out", str(out)]) == 0
    assert out.stat().st_size > 0


def test_the_matched_fig3_tells_the_critics_apart_and_gives_each_its_steps(tmp_path):
    write_runs(tmp_path, "fetch-push", "uvfa-her_clip_uvfa=1", 2, [1000, 2000], figure="fig3-matched")
    write_runs(tmp_path, "fetch-push", "successor-her_successor_batches=1", 2, [1000, 2000, 3000], figure="fig3-matched")
    for run in (tmp_path / "fig3-matched" / "fetch-push").glob("*/seed*"):
        critic = "uvfa" if "uvfa" in run.parent.name else "successor"
        settings = TrainConfig.for_task("fetch-push", critic=critic, batch_size=128 if critic == "uvfa" else 256).to_dict()
        (run / "config.json").write_text(json.dumps({"settings": settings}))
    ax = fig3(data=tmp_path, matched=True).axes[0]
    assert "3x256, batch 128, 40 updates per 2 rollouts (2 runs); 3x256, batch 256, 40 updates per 2 rollouts (2 runs)" in ax.get_title()
    styles = {line.get_label(): line.get_linestyle() for line in ax.get_lines()}
    assert sorted(styles.values()) == ["-", "--"]  # alone for its critic, each setting keeps the critic's line style
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("UVFA" in t and "to 2,000 steps" in t for t in labels)
    assert any("successor" in t and "to 3,000 steps" in t for t in labels)
    assert "budget 2,000-3,000 steps" in ax.get_title()


def test_the_registry_colours_by_selector_and_styles_by_critic():
    assert style("uvfa-her")["color"] == style("successor-her")["color"] == style("her")["color"]
    assert style("uvfa-her")["linestyle"] == "-" and style("successor-her")["linestyle"] == "--"
    assert len({style(m)["color"] for m in ("her", "achieved", "omega", "esm", "esm-relative")}) == 5
    assert method("successor-esm_k=8").variant == "k=8" and "k=8" in style("successor-esm_k=8")["label"]
    assert method("not-a-method") is None and style("not-a-method")["label"] == "not-a-method"
    assert "variant" in style("successor-esm-relative")["label"]


def test_behaviour_goal_stats_reads_rollouts(tmp_path):
    from esm_lite.figures import behaviour_goal_stats
    from esm_lite.tasks import get_task
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"settings": {"selector_warmup": 2}}))
    start = get_task("point-umaze").cell_xy("r")
    with open(run / "rollouts.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["episode", "epoch", "length", "reached", "bg_0", "bg_1", "dg_0", "dg_1"])
        writer.writeheader()
        for i in range(8):  # 2 warm-up rollouts, then 6: three pairs at distance 0, 1, 2 from the start
            d = 0.0 if i < 2 else float((i - 2) // 2)
            writer.writerow({"episode": i, "epoch": 1, "length": 10 * (i + 1), "reached": int(d == 0),
                             "bg_0": start[0] + d, "bg_1": start[1], "dg_0": 0, "dg_1": 0})
    stats = behaviour_goal_stats(run, "point-umaze")
    np.testing.assert_allclose(stats["distance"], [0.0, 1.0, 2.0])
    np.testing.assert_allclose(stats["near_start"], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(stats["length"], [35, 55, 75])
    np.testing.assert_allclose(stats["reached"], [1.0, 0.0, 0.0])
    assert behaviour_goal_stats(run, "point-umaze", parts=7) is None


def write_step_run(folder, succeeds: bool = True) -> None:
    """A fake maze run: an evaluation every 3,000 env steps to 49,000, test success 1 after 20,000 (or never)."""
    folder.mkdir(parents=True)
    with open(folder / "progress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for i, s in enumerate(range(1000, 50_000, 3000)):
            writer.writerow({**{c: 0 for c in COLUMNS}, "epoch": i + 1, "env_steps": s,
                             "test_success": float(s > 20_000 and succeeds)})


def test_maze_defaults_figure_has_a_panel_per_stage(tmp_path):
    from esm_lite.figures import MAZE_DEFAULT_STAGES, maze_defaults
    for _, sub, variants in MAZE_DEFAULT_STAGES:
        for variant in variants:
            for seed in range(2):
                write_step_run(tmp_path / "benchmarks" / "point-umaze" / sub / variant / f"seed{seed}", "noise_beta" in variant)
    fig = maze_defaults(data=tmp_path)
    assert len(fig.axes) == 4 and all(ax.get_xlim() == (0, 40_000) for ax in fig.axes)
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 2, 2, 2]  # each panel: its stage's two critics only
    assert sorted(line.get_linestyle() for line in fig.axes[3].get_lines()) == ["-", "--"]  # UVFA solid, successor dashed
    assert max(fig.axes[2].get_lines()[0].get_ydata()) == 0 and fig.axes[3].get_lines()[0].get_ydata()[-1] == 1
    with pytest.raises(FileNotFoundError, match="no runs under"):
        maze_defaults(data=tmp_path / "empty")


def test_maze_n_step_figure_has_a_panel_per_maze_and_a_curve_per_setting(tmp_path):
    from esm_lite.figures import maze_n_step
    for task in ("point-umaze", "point-smaze"):
        for variant in ("uvfa-her_n_step=1", "uvfa-her_n_step=16", "uvfa-her_n_step=4"):
            for seed in range(2):
                write_step_run(tmp_path / "benchmarks" / task / variant / f"seed{seed}", "n_step=16" in variant)
    fig = maze_n_step(data=tmp_path, tasks=("point-umaze", "point-smaze"))
    assert len(fig.axes) == 2 and all(ax.get_xlim() == (0, 40_000) for ax in fig.axes)
    lines = fig.axes[0].get_lines()
    assert len(lines) == 2  # n_step 1 and 16; other settings are left out
    assert max(lines[0].get_ydata()) == 0 and lines[1].get_ydata()[-1] == 1
    with pytest.raises(FileNotFoundError, match="no runs under"):
        maze_n_step(data=tmp_path, tasks=("point-medium",))


def test_exploration_figure_reads_the_share_of_the_path_to_the_goal(tmp_path):
    from esm_lite.figures import fig2_explore
    fake_fig2_data(tmp_path)
    fig = fig2_explore(data=tmp_path, task="point-medium")  # its goal cell is 10 cells from the start
    line = fig.axes[0].get_lines()[0]
    # at the last common step (6,000) the three seeds stand at farthest cells 5, 4 and 4 of 10
    assert line.get_ydata()[-1] == pytest.approx(0.4)
    assert "10 cells from the start" in fig._suptitle.get_text()


def test_raw_heads_and_critics_figures_are_drawn_from_data(tmp_path):
    from esm_lite.figures import critics, raw_heads
    folder = tmp_path / "benchmarks" / "critics" / "fetch-reach"
    for variant, loss in (("successor-her_unit_features=0", 20.0), ("successor-her_unit_features=1", 0.01)):
        for seed in range(2):
            run = folder / variant / f"seed{seed}"
            run.mkdir(parents=True)
            with open(run / "progress.csv", "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=COLUMNS)
                writer.writeheader()
                for i, s in enumerate((500, 1000, 1500), 1):
                    writer.writerow({c: 0 for c in COLUMNS} | {"epoch": i, "env_steps": s, "critic_loss": loss * i})
    fig = raw_heads(data=tmp_path)
    loss_axis = fig.axes[0]
    assert loss_axis.get_yscale() == "log"
    labels = [t.get_text() for t in loss_axis.get_legend().get_texts()]
    assert any("unit_features=0" in t for t in labels) and any("unit_features=1" in t for t in labels)
    styles = {line.get_linestyle() for line in loss_axis.get_lines()}
    assert len(styles) == 2  # two settings of one method: one colour, two dashes
    assert critics(data=tmp_path, tasks=("fetch-reach",)).axes
    with pytest.raises(FileNotFoundError, match="unit_features"):
        raw_heads(data=tmp_path / "nothing")


def test_many_settings_of_one_method_each_get_their_own_look():
    import matplotlib.pyplot as plt

    from esm_lite.figures import plot_median_band
    curves = {f"successor-her_k={i}": (np.arange(3), np.full((2, 3), 0.5), 2) for i in range(12)}
    fig, ax = plt.subplots()
    plot_median_band(ax, curves, "test success")
    looks = {(line._unscaled_dash_pattern, line.get_marker()) for line in ax.get_lines()}
    assert len(ax.get_lines()) == 12 and len(looks) == 12
    assert len({line.get_color() for line in ax.get_lines()}) == 1  # one method, one colour
    plt.close(fig)


def test_coinciding_medians_are_said_on_the_panel():
    import matplotlib.pyplot as plt
    from esm_lite.figures import coinciding_medians, plot_median_band
    flat = np.full((3, 4), 0.1)
    curves = {"uvfa-her": (np.arange(4), flat, 3), "uvfa-omega": (np.arange(4), flat.copy(), 3),
              "successor-esm": (np.arange(4), flat + np.array([0, 0, 0.1, 0]), 3)}
    assert coinciding_medians(curves) == [["uvfa-her", "uvfa-omega"]]
    fig, ax = plt.subplots()
    plot_median_band(ax, curves, "test success")
    assert any("HER (UVFA) = OMEGA (UVFA)" in t.get_text() for t in ax.texts)
    plt.close(fig)


def test_push_levers_reads_the_screens_and_the_defaults_it_names(tmp_path):
    from esm_lite.figures import PUSH_DEFAULTS, PUSH_SCREENS, push_levers
    for sub, seeds in ((PUSH_SCREENS[0][2], 1), (PUSH_DEFAULTS[0][2], 3)):
        for seed in range(seeds):
            folder = tmp_path / sub / f"seed{seed}"
            folder.mkdir(parents=True)
            with open(folder / "progress.csv", "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=COLUMNS)
                writer.writeheader()
                for i in range(1, 31):
                    writer.writerow({**{c: 0 for c in COLUMNS}, "epoch": i, "env_steps": 1000 * i,
                                     "test_success": float(i % 2)})  # 0, 1, 0, 1, ...: 0.5 as a 10-point mean
    fig = push_levers(data=tmp_path)
    left, right = fig.axes[:2]
    labels = [t.get_text() for t in left.get_legend().get_texts()]
    assert labels == [f"HER (UVFA) [{PUSH_SCREENS[0][1]}] (1 seed)"]
    assert [t.get_text() for t in right.get_legend().get_texts()] == [f"HER (UVFA) [{PUSH_DEFAULTS[0][1]}] (3 seeds)"]
    assert abs(left.get_lines()[0].get_ydata()[-1] - 0.5) < 1e-9 and "30,000" in left.get_title()
    with pytest.raises(FileNotFoundError, match="PUSH_SCREENS"):
        push_levers(data=tmp_path / "none")


def test_maze_noise_figure_labels_white_and_pink_noise_per_critic(tmp_path):
    from esm_lite.figures import maze_noise
    for variant in ("uvfa-her_n_step=16", "uvfa-her_noise_beta=1.0", "successor-her_noise_beta=1.0", "uvfa-her_n_step=1"):
        for seed in range(2):
            write_step_run(tmp_path / "benchmarks" / "point-umaze" / variant / f"seed{seed}", "noise" in variant)
    fig = maze_noise(data=tmp_path, tasks=("point-umaze",))
    assert len(fig.axes) == 2  # UVFA, then the successor critic
    uvfa, successor = (ax.get_legend_handles_labels()[1] for ax in fig.axes)
    assert uvfa == ["HER (UVFA): white noise (Table II) (2 seeds)", "HER (UVFA) [pink noise] (2 seeds)"]
    assert successor == ["HER (successor) [pink noise] (2 seeds)"]  # the 1-step runs are left out


def fake_fetch_runs(root, lengths, moved=lambda name, epoch: epoch / 100):
    """progress.csv of fetch-push runs: {method: steps}, 3 seeds each, epochs of 1,000 steps;
    goal_moved is ``moved(method, epoch)``, and seed 1's test success is 0.6 from 7,000 steps on."""
    for name, steps in lengths.items():
        for seed in range(3):
            folder = root / "fig2" / "fetch-push" / name / f"seed{seed}"
            folder.mkdir(parents=True)
            with open(folder / "progress.csv", "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=COLUMNS + ["goal_moved"])
                writer.writeheader()
                for i in range(1, steps // 1000 + 1):
                    writer.writerow({**{c: 0 for c in COLUMNS}, "epoch": i, "env_steps": 1000 * i, "goal_moved": moved(name, i),
                                     "test_success": 0.6 if seed == 1 and i >= 7 else 0.1})


def test_moved_by_window_compares_runs_over_the_steps_every_one_holds(tmp_path):
    from esm_lite.figures import moved_by_window
    fake_fetch_runs(tmp_path, {"successor-her": 20_000, "successor-omega": 10_000})
    edges, table = moved_by_window(tmp_path / "fig2" / "fetch-push", window=5000)
    assert edges == [0, 5000, 10_000]  # the shorter method's 10,000 steps, not the longer one's 20,000
    her = table["successor-her"]
    assert [s["seed"] for s in her] == ["seed0", "seed1", "seed2"]
    np.testing.assert_allclose(her[0]["moved"], [0.03, 0.08])  # epochs 1-5 and 6-10
    assert her[1]["first_0.5"] == 7000 and her[0]["first_0.5"] is None
    assert her[1]["last_5_tests"] == pytest.approx((0.1 + 4 * 0.6) / 5)  # evaluations 6-10, not to 20,000
    edges, table = moved_by_window(tmp_path / "fig2" / "fetch-push", ["successor-her"], window=5000, until=20_000)
    assert edges[-1] == 20_000 and list(table) == ["successor-her"]
    with pytest.raises(ValueError, match="successor-esm: no such folder"):
        moved_by_window(tmp_path / "fig2" / "fetch-push", ["successor-esm"])


def test_successor_panel_leaves_esm_earlier_minibatch_runs_to_the_left_panel(tmp_path):
    from esm_lite.figures import fetch_explore
    fake_fetch_runs(tmp_path, {"uvfa-her": 5000, "successor-esm_successor_batches=2": 5000, "successor-her": 8000,
                               "successor-esm": 8000})
    left, right = fetch_explore(data=tmp_path).axes[:2]
    labels = [[line.get_label() for line in ax.get_lines()] for ax in (left, right)]
    assert any("successor_batches=2" in label for label in labels[0])
    assert not any("successor_batches=2" in label for label in labels[1])
    assert any(label.startswith("HER (successor)") for label in labels[1])
    assert "ESM variant" not in right.get_title()  # no esm-relative runs here


def test_selection_lite_draws_two_panels_of_medians_in_the_registry_colours(tmp_path):
    from esm_lite.figures import selection_lite
    from esm_lite.methods import style
    fake_fig2_data(tmp_path, methods=("successor-esm", "uvfa-her", "successor-her"))
    fig = selection_lite(data=tmp_path, task="point-medium")
    panels = [ax for ax in fig.axes if ax.get_lines()]
    assert len(panels) == 2  # Fig. 2 and Fig. 4; HER on the successor critic left out
    for ax in panels:
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == ["HER (UVFA) (3 seeds)", "ESM (successor) (3 seeds)"]
        assert [line.get_color() for line in lines] == [style("uvfa-her")["color"], style("successor-esm")["color"]]
        assert len({(line.get_linestyle(), line.get_marker()) for line in lines}) == 2  # overlapping medians apart
        her, esm = lines  # ESM on top, hollow markers: in Fig. 4 its median lies on OMEGA's
        assert esm.get_zorder() > her.get_zorder() and esm.get_markerfacecolor() == "none"
    assert len(panels[0].collections) == 2 and len(panels[1].collections) == 2  # a band per method in each panel
    assert "Fig. 2" in panels[0].get_title() and "Fig. 4" in panels[1].get_title()
    assert "test success" in panels[0].get_ylabel() and "own" in panels[1].get_ylabel()  # each panel says what it shows
    assert not fig._suptitle


def test_push_exploration_draws_every_selector_on_the_successor_critic_to_a_common_budget(tmp_path):
    from esm_lite.figures import push_exploration
    fake_fetch_runs(tmp_path, {"successor-her": 20_000, "successor-omega": 20_000, "successor-esm": 20_000,
                               "uvfa-her": 20_000}, moved=lambda name, i: 0.5 if "omega" in name else 0.1)
    fig = push_exploration(data=tmp_path, until=12_000)
    (ax,) = fig.axes
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels == ["HER (successor) (3 seeds)", "OMEGA (successor) (3 seeds)", "ESM (successor) (3 seeds)"]
    assert len({line.get_color() for line in ax.get_lines()}) == 3  # the registry's colour per selector
    assert max(max(line.get_xdata()) for line in ax.get_lines()) <= 12_000 and ax.get_xlim() == (0, 12_000)
    omega = ax.get_lines()[1]
    assert omega.get_ydata()[-1] == pytest.approx(0.5)
    with pytest.raises(FileNotFoundError):
        push_exploration(data=tmp_path / "none")


def test_push_above_from_gives_where_one_median_stays_above_the_other(tmp_path):
    from esm_lite.figures import push_above_from
    fake_fetch_runs(tmp_path, {"successor-her": 20_000, "successor-esm": 20_000},
                    moved=lambda name, i: (0.5 if i >= 8 else 0.0) if "esm" in name else 0.1)
    above = push_above_from(data=tmp_path, until=16_000)  # ESM's trailing mean passes HER's 0.1 after 8,000 steps
    assert above is not None and 8_000 < above <= 10_000
    assert push_above_from("successor-her", "successor-esm", data=tmp_path, until=16_000) is None


def fake_push_esm_runs(root):
    for name in ("successor-her", "successor-esm"):
        for seed in range(2):
            folder = root / "fig2" / "fetch-push" / name / f"seed{seed}"
            folder.mkdir(parents=True)
            with open(folder / "progress.csv", "w", newline="") as fh:
                fh.write("epoch,env_steps,psi_rank,psi_F_p50\n1,1000,3.0,0.99\n2,2000,1.1,1.0\n")
            with open(folder / "rollouts.csv", "w", newline="") as fh:  # 2 warm-up episodes, then 4 selected goals
                fh.write("episode,epoch,length,reached,bg_0,bg_1,bg_2\n")
                for e, (reached, z) in enumerate([(0, 0.42), (0, 0.42), (1, 0.42), (0, 0.025), (0, 0.42), (0, 0.42)]):
                    fh.write(f"{e},1,50,{reached},1.3,0.7,{z if name == 'successor-esm' else 0.42}\n")


def test_push_goal_shares_gives_the_share_of_goals_reached_and_below_the_table(tmp_path):
    from esm_lite.figures import push_goal_shares
    fake_push_esm_runs(tmp_path)
    fig, shares = push_goal_shares(data=tmp_path, warmup=2)
    assert list(shares) == ["successor-her", "successor-esm"]
    assert shares["successor-esm"] == [(0.25, 0.25), (0.25, 0.25)] and shares["successor-her"][0] == (0.25, 0.0)
    _, cut = push_goal_shares(data=tmp_path, warmup=2, until=200)  # the rollouts that end by 200 env steps: episodes 2, 3
    assert cut["successor-esm"] == [(0.5, 0.5), (0.5, 0.5)] and cut["successor-her"][0] == (0.5, 0.0)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_xticklabels()] == ["HER", "ESM"]
    with pytest.raises(FileNotFoundError):
        push_goal_shares(data=tmp_path / "none")


def test_push_psi_rank_draws_the_rank_alone_in_esms_colour_one_dash_per_seed(tmp_path):
    from esm_lite.methods import style
    from esm_lite.figures import push_psi_rank
    fake_push_esm_runs(tmp_path)
    fig = push_psi_rank(data=tmp_path, until=1500)
    (ax,) = fig.axes  # no twin axis
    seeds = [line for line in ax.get_lines() if line.get_label().startswith("seed")]
    assert [line.get_label() for line in seeds] == ["seed 0", "seed 1"]
    assert all(line.get_color() == style("successor-esm")["color"] for line in seeds)  # the method's colour
    assert len({line.get_linestyle() for line in seeds}) == 2
    assert all(list(line.get_xdata()) == [1000.0] for line in seeds)  # cut at until
    with pytest.raises(FileNotFoundError):
        push_psi_rank(data=tmp_path / "none")


def test_eq6_on_maze_numbers_the_chosen_goals_and_keeps_S_legible():
    from esm_lite.figures import eq6_on_maze
    from esm_lite.tasks import get_task

    rng, start = np.random.default_rng(0), get_task("point-smaze").cell_xy("r")

    class Buffer:
        obs = rng.normal(size=(3, 5, 4))

    def esm(shift):
        candidates = start + rng.normal(scale=0.5, size=(20, 2))
        scores = rng.normal(size=20) + shift
        chosen = np.argsort(-scores)[:3]
        return dict(candidates=candidates, scores=scores, ep=rng.integers(3, size=10), t=rng.integers(5, size=10),
                    U=np.arange(4), goals=candidates[chosen])
    fig = eq6_on_maze({"spread": (esm(0.0), Buffer()), "collapsed": (esm(5.0), Buffer())}, "point-smaze", start)
    panels = [ax for ax in fig.axes if ax.get_title().startswith("psi")]
    assert [ax.get_title().split(":")[0] for ax in panels] == ["psi spread", "psi collapsed"]
    for ax in panels:
        numbers = [t.get_text() for t in ax.texts if t.get_text().isdigit()]
        assert numbers == ["1", "2", "3"]
        s_label = next(t for t in ax.texts if t.get_text() == "S")
        assert s_label.get_zorder() > max(c.get_zorder() for c in ax.collections) and s_label.get_bbox_patch() is not None
    colours = [ax.collections[0].norm for ax in panels]
    assert colours[0].vmin == colours[1].vmin and colours[0].vmax == colours[1].vmax  # one colour range


def test_omega_selection_zooms_to_the_candidates_and_the_start(tmp_path):
    from esm_lite.figures import omega_selection

    class Density:
        def log_density(self, points):
            return -np.sum(points ** 2, axis=1)

    cands = np.array([[0.5, -1.5], [0.8, -1.8], [1.0, -1.6]])
    info = dict(candidates=cands[None], q=np.array([[0.1, 0.5, 0.9]]), picks=[1], cutoff=0.4, density=Density())
    fig = omega_selection(info, "point-smaze", start=np.array([1.0, -2.0]))
    ax = fig.axes[0]
    assert ax.get_xlim()[0] <= 0.5 and ax.get_xlim()[1] >= 1.0 and ax.get_ylim()[0] <= -2.0
    assert "x" in ax.get_xlabel() and ax.get_ylabel() == "y"
    labels = ax.get_legend_handles_labels()[1]
    assert "start S" in labels and "OMEGA's pick" in labels and len(labels) == 4
    assert "2 of 3 candidates achievable" in ax.get_title()


def test_text_progress_bars_show_where_a_live_run_ended(capsys):
    from esm_lite import figures, train

    widget_bar = train.tqdm
    with figures.text_progress_bars():
        bar = train.tqdm(total=30, desc="live run")
        bar.update(30)
        bar.close()
    assert train.tqdm is widget_bar  # restored afterwards
    assert "30/30" in capsys.readouterr().out
    with figures.text_progress_bars():  # a last epoch past the budget: the bar ends at 100 % of the steps run
        bar = train.tqdm(total=30, desc="live run")
        bar.update(20)
        bar.update(16)
        bar.close()
    out = capsys.readouterr().out
    assert "36/36" in out and "100%" in out
    assert out.count("live run") == 1 and "\r" not in out and "0/30" not in out  # one line per bar: its last state


def test_text_progress_bars_live_update_one_display_in_place(capsys, monkeypatch):
    import IPython.display
    from esm_lite import figures, train

    shown = []  # (display id, text) of each display or update

    class Handle:
        def __init__(self, n):
            self.n = n

        def update(self, obj, raw=False):
            shown.append((self.n, obj["text/plain"]))

    def display(obj, raw=False, display_id=False):
        assert raw and display_id
        shown.append((len(shown), obj["text/plain"]))
        return Handle(shown[-1][0])

    monkeypatch.setattr(IPython.display, "display", display)
    with figures.text_progress_bars(live=True):
        for run in ("first run", "second run"):
            bar = train.tqdm(total=30, desc=run, mininterval=0)
            for _ in range(3):
                bar.update(12)  # past the budget in the last step: ends at 36/36
            bar.close()
    assert capsys.readouterr().out == ""  # nothing on stdout: the display is the bar
    ids = sorted({n for n, _ in shown})
    assert len(ids) == 2  # one display per run, updated in place
    for n, run in zip(ids, ("first run", "second run")):
        states = [text for m, text in shown if m == n]
        assert len(states) >= 3 and all(run in text for text in states)  # it moved while the run went on
        assert "36/36" in states[-1] and "100%" in states[-1]  # its last state, the one a saved notebook keeps


def test_selection_lite_reads_only_the_methods_it_names(tmp_path):
    from esm_lite.figures import fig2_final_tests, selection_lite
    fake_fig2_data(tmp_path, methods=("successor-esm", "uvfa-her", "successor-her"))
    running = tmp_path / "fig2" / "point-medium" / "successor-her" / "seed0"
    (running / "config.json").write_text(json.dumps({"status": "running"}))
    rows = (running / "progress.csv").read_text().splitlines()
    (running / "progress.csv").write_text("\n".join(rows[:3]) + "\n")  # a run in progress: never read, no warning
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = selection_lite(data=tmp_path, task="point-medium")
        finals = fig2_final_tests(data=tmp_path, task="point-medium")
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert labels == ["HER (UVFA) (3 seeds)", "ESM (successor) (3 seeds)"]
    assert list(finals) == ["uvfa-her", "successor-esm"] and all(list(v) == [0, 1, 2] for v in finals.values())
    assert "seeds 0-2" in fig.texts[0].get_text()


def test_a_run_still_in_progress_does_not_cut_the_curves_of_finished_seeds(tmp_path):
    from esm_lite.figures import curves_on_step_grid, load_curves
    write_runs(tmp_path, "fetch-push", "uvfa-her", 3, [1000 * i for i in range(1, 11)])
    seed2 = tmp_path / "fig3" / "fetch-push" / "uvfa-her" / "seed2"
    for seed in range(3):  # seeds 0-1 finished, seed 2 still running at 3,000 steps
        status = "running" if seed == 2 else "finished"
        (seed2.parent / f"seed{seed}" / "config.json").write_text(json.dumps({"status": status}))
    rows = (seed2 / "progress.csv").read_text().splitlines()
    (seed2 / "progress.csv").write_text("\n".join(rows[:4]) + "\n")
    with pytest.warns(UserWarning, match="still running at 3,000 env steps"):
        steps, values, n = load_curves(tmp_path / "fig3" / "fetch-push")["uvfa-her"]
    assert n == 2 and steps[-1] == 10_000
    with pytest.warns(UserWarning, match="still running"):
        assert curves_on_step_grid(tmp_path / "fig3" / "fetch-push")["uvfa-her"][0][-1] == 10_000
    # a run marked running whose process stopped as long as the others (a stale status) stays in
    (seed2 / "progress.csv").write_text("\n".join(rows) + "\n")
    assert load_curves(tmp_path / "fig3" / "fetch-push")["uvfa-her"][2] == 3
    # with no finished seed, a running seed shorter than the longest is left out too
    for seed in range(2):
        (seed2.parent / f"seed{seed}" / "config.json").write_text(json.dumps({"status": "running"}))
    (seed2 / "progress.csv").write_text("\n".join(rows[:4]) + "\n")
    with pytest.warns(UserWarning):
        assert load_curves(tmp_path / "fig3" / "fetch-push")["uvfa-her"][2] == 2


def test_curves_of_named_seeds_leave_the_other_seeds_and_their_warnings_out(tmp_path):
    import warnings
    from esm_lite.figures import load_curves
    write_runs(tmp_path, "fetch-push", "uvfa-her", 4, [1000 * i for i in range(1, 11)])
    seed3 = tmp_path / "fig3" / "fetch-push" / "uvfa-her" / "seed3"
    (seed3 / "config.json").write_text(json.dumps({"status": "running"}))
    rows = (seed3 / "progress.csv").read_text().splitlines()
    (seed3 / "progress.csv").write_text("\n".join(rows[:4]) + "\n")   # seed 3 still running at 3,000 steps
    with warnings.catch_warnings():
        warnings.simplefilter("error")                                  # seed 3 is not read, so no warning
        steps, values, n = load_curves(tmp_path / "fig3" / "fetch-push", seeds=range(3))["uvfa-her"]
    assert n == 3 and steps[-1] == 10_000
    assert load_curves(tmp_path / "fig3" / "fetch-push", seeds=[1])["uvfa-her"][2] == 1


def test_the_matched_fig3_pools_the_held_out_seeds_of_the_same_settings(tmp_path):
    from esm_lite.figures import MATCHED_POOL, pooled_curves
    variant, extra = next(iter(MATCHED_POOL["fetch-push"].items()))
    write_runs(tmp_path, "fetch-push", variant, 3, [1000, 2000], figure="fig3-matched")
    write_runs(tmp_path, "fetch-push", "uvfa-her_clip_uvfa=1", 3, [1000, 2000], figure="fig3-matched")
    assert extra == "benchmarks/fetch-push/default"
    held_out = tmp_path / extra
    write_runs(tmp_path, "fetch-push", "default", 6, [1000, 2000], figure="benchmarks")
    for seed in (0, 1, 2):  # the held-out check holds seeds 3-5 only
        shutil.rmtree(held_out / f"seed{seed}")
    settings = TrainConfig.for_task("fetch-push", critic="successor").to_dict()
    for run in list((tmp_path / "fig3-matched" / "fetch-push" / variant).glob("seed*")) + list(held_out.glob("seed*")):
        (run / "config.json").write_text(json.dumps({"settings": settings | {"seed": int(run.name[4:])}}))
    curves = pooled_curves(tmp_path, "fetch-push")
    assert curves[variant][2] == 6 and curves["uvfa-her_clip_uvfa=1"][2] == 3
    labels = [t.get_text() for t in fig3(data=tmp_path, matched=True).axes[0].get_legend().get_texts()]
    assert any("6 seeds" in t for t in labels)
    (held_out / "seed4" / "config.json").write_text(json.dumps({"settings": settings | {"seed": 4, "batch_size": 128}}))
    with pytest.raises(ValueError, match="differ in the seed"):
        pooled_curves(tmp_path, "fetch-push")


def test_the_factor_figure_puts_each_critics_variants_beside_it_in_plain_words(tmp_path):
    from esm_lite.figures import FACTOR_LABELS, fig3_factors
    with pytest.raises(FileNotFoundError, match="fig3-factors-rule"):
        fig3_factors(data=tmp_path)
    for variant in ("uvfa-her_clip_uvfa=1_uvfa_output=sigmoid", "successor-her_unit_features=0"):
        write_runs(tmp_path, "fetch-push", variant, 2, [1000, 2000], figure="fig3-factors")
    for variant in ("uvfa-her_clip_uvfa=1", "successor-her_successor_batches=1"):
        write_runs(tmp_path, "fetch-push", variant, 4, [1000, 2000], figure="fig3-matched")
    fig = fig3_factors(data=tmp_path)
    left, right = ([t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes)
    assert left == [f"{FACTOR_LABELS['uvfa-her_clip_uvfa=1']} (3 seeds)", "UVFA, Q bounded to [0, 1] (2 seeds)"]
    assert right == [f"{FACTOR_LABELS['successor-her_successor_batches=1']} (3 seeds)", "successor, raw heads (2 seeds)"]
    colours = [line.get_color() for line in fig.axes[0].get_lines()]
    assert len(set(colours)) == len(colours)


def test_the_precision_figure_sets_bf16_beside_the_defaults_fp32_runs_on_the_same_seeds(tmp_path):
    from esm_lite.figures import precision
    with pytest.raises(FileNotFoundError, match="reproduce precision"):
        precision(data=tmp_path)
    write_runs(tmp_path, "fetch-push", "successor-her_successor_batches=1", 5, [1000, 2000], figure="fig3-matched")
    write_runs(tmp_path, "fetch-push", "successor-her_precision=bf16", 3, [1000, 2000],
               figure="benchmarks/speed/bf16")
    for config in (tmp_path / "benchmarks/speed/bf16/fetch-push/successor-her_precision=bf16").glob("seed*"):
        (config / "config.json").write_text(json.dumps({"settings": {"updates_per_step": 0.4, "batch_size": 256,
                                                                      "layers": 3, "hidden": 256}}))
    fig = precision(data=tmp_path)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["HER (successor) [precision=fp32] (3 seeds)", "HER (successor) [precision=bf16] (3 seeds)"]
    assert "updates per env step, batch 256, 3x256" in fig.axes[0].get_title().replace("\n", " ")
    assert "fetch-push" in fig.axes[0].get_title() and len(fig.axes) == 1  # no maze panel without its bf16 runs


def test_the_blas_figure_sets_the_avx512_kernels_beside_the_defaults_runs_on_the_same_seeds(tmp_path):
    from esm_lite.figures import blas_kernels
    with pytest.raises(FileNotFoundError, match="reproduce blas"):
        blas_kernels(data=tmp_path)
    write_runs(tmp_path, "fetch-push", "successor-her_successor_batches=1", 4, [1000, 2000, 3000], figure="fig3-matched")
    write_runs(tmp_path, "fetch-push", "successor-her_blas=avx512", 3, [1000, 2000], figure="benchmarks/speed/blas")
    for config in (tmp_path / "benchmarks/speed/blas/fetch-push/successor-her_blas=avx512").glob("seed*"):
        (config / "config.json").write_text(json.dumps({"settings": {"batch_size": 256, "layers": 3, "hidden": 256}}))
    fig = blas_kernels(data=tmp_path)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["HER (successor) [blas=default] (3 seeds)", "HER (successor) [blas=avx512] (3 seeds)"]
    assert "read to 2,000 env steps" in fig.axes[0].get_title().replace("\n", " ")  # the budget both hold
    assert len(fig.axes) == 1  # no maze panels without their avx512 runs
    write_runs(tmp_path, "fetch-push", "default", 6, [1000, 2000, 3000], figure="benchmarks")  # seeds 3-5 count
    labels = [t.get_text() for t in blas_kernels(data=tmp_path).axes[0].get_legend().get_texts()]
    assert labels == ["HER (successor) [blas=default] (6 seeds)", "HER (successor) [blas=avx512] (3 seeds)"]
