import csv
import json

import numpy as np
import pytest

import esm_lite.runs as runs_module
import esm_lite.train as train_module
from esm_lite.agent import DDPG
from esm_lite.config import TrainConfig
from esm_lite.train import COLUMNS, read_progress, train

# tiny runs: a fixed 5 updates per cycle and an evaluation per epoch, on every task
TINY = dict(steps=300, cycles_per_epoch=1, updates_per_cycle=5, updates_per_step=0.0, eval_every=0, batch_size=32,
            hidden=16, layers=1)


def tiny_config(task="fetch-reach", **kw):
    return TrainConfig.for_task(task, **{**TINY, **kw})


def rows_without_wall_clock(path):
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in read_progress(path)]


def test_run_folder_holds_config_progress_and_checkpoint(tmp_path):
    run = train(tiny_config(), tmp_path / "run", progress_bar=False)
    record = json.loads(run.config_path.read_text())
    assert record["settings"]["task"] == "fetch-reach" and record["seed"] == 0
    assert record["status"] == "finished" and record["wall_s"] > 0
    session = record["sessions"][0]
    assert {"command", "commit", "machine", "started"} <= set(session)
    with open(run.progress_path) as fh:
        assert csv.DictReader(fh).fieldnames == COLUMNS + ["goal_moved"]
    rows = read_progress(run.progress_path)
    assert [r["epoch"] for r in rows] == [1, 2, 3]
    assert [r["env_steps"] for r in rows] == [100, 200, 300]
    assert [r["updates"] for r in rows] == [5, 10, 15]
    assert all(0 <= r["test_success"] <= 1 for r in rows)
    assert all(r["goal_moved"] > 0.5 for r in rows)  # on fetch-reach the achieved goal is the gripper: it moves
    assert run.checkpoint_path.exists()


def test_maze_run_records_how_far_it_explored(tmp_path, interrupted_run):
    config = tiny_config("point-umaze", steps=1200)
    run = train(config, tmp_path / "run", progress_bar=False)
    with open(run.progress_path) as fh:
        assert csv.DictReader(fh).fieldnames == COLUMNS + ["farthest_cell", "cells_visited"]
    rows = read_progress(run.progress_path)
    farthest = [r["farthest_cell"] for r in rows]
    assert farthest == sorted(farthest) and 0 <= farthest[-1] <= 6  # never shrinks; the goal cell is 6 away
    assert all(0 < r["cells_visited"] <= 1 for r in rows)
    assert len(rows) >= 2
    interrupted_run(config, tmp_path / "cut", epoch=2)
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    assert rows_without_wall_clock(resumed.progress_path) == rows_without_wall_clock(run.progress_path)


def test_maze_coverage_counts_cells_along_the_path():
    from esm_lite.tasks import MazeCoverage, get_task

    task = get_task("point-smaze")
    coverage = MazeCoverage(task)
    assert coverage.goal_distance == 10 and coverage.row() == {"farthest_cell": 0, "cells_visited": 0.0}
    coverage.add(np.stack([task.cell_xy("r"), task.cell_xy("r") + [1.0, 0.0]]))  # the start and its right neighbour
    assert coverage.row() == {"farthest_cell": 1, "cells_visited": round(2 / 11, 4)}
    coverage.add(task.cell_xy("g")[None] + 0.3)  # within the goal cell
    assert coverage.row()["farthest_cell"] == 10


def test_successor_run_records_how_much_psi_varies(tmp_path):
    run = train(tiny_config(critic="successor", successor_dim=8), tmp_path / "run", progress_bar=False)
    with open(run.progress_path) as fh:
        assert csv.DictReader(fh).fieldnames == COLUMNS + ["psi_F_p50", "psi_rank", "goal_moved"]
    rows = read_progress(run.progress_path)
    assert all(-1 <= r["psi_F_p50"] <= 1 and 1 <= r["psi_rank"] <= 8 for r in rows)


@pytest.mark.parametrize("task", ["fetch-reach", "point-umaze"])
def test_same_seed_same_progress(tmp_path, task):
    kw = dict(steps=1200) if task == "point-umaze" else {}
    a = train(tiny_config(task, **kw), tmp_path / "a", progress_bar=False)
    b = train(tiny_config(task, **kw), tmp_path / "b", progress_bar=False)
    c = train(tiny_config(task, seed=1, **kw), tmp_path / "c", progress_bar=False)
    assert rows_without_wall_clock(a.progress_path) == rows_without_wall_clock(b.progress_path)
    assert rows_without_wall_clock(a.progress_path) != rows_without_wall_clock(c.progress_path)


@pytest.mark.parametrize("task", ["fetch-reach", "point-umaze"])
def test_environments_in_subprocesses_give_the_same_rows(tmp_path, task):
    # on the maze, ACHIEVED's goals after a 2-episode warm-up end rollouts early: the inactive-env path runs
    kw = dict(steps=1500, goals="achieved", selector_warmup=2) if task == "point-umaze" else {}
    here = train(tiny_config(task, **kw), tmp_path / "here", progress_bar=False)
    apart = train(tiny_config(task, num_envs=2, **kw), tmp_path / "apart", progress_bar=False)
    assert rows_without_wall_clock(apart.progress_path) == rows_without_wall_clock(here.progress_path)
    assert (apart.dir / "rollouts.csv").read_text() == (here.dir / "rollouts.csv").read_text()
    if task == "point-umaze":
        with open(here.rollouts_path) as fh:
            lengths = [int(r["length"]) for r in csv.DictReader(fh)]
        assert min(lengths) < max(lengths)  # some rollouts ended at their goal, others ran on


def test_rounds_of_subprocess_environments(tmp_path):
    run = train(tiny_config(episodes_per_cycle=4, num_envs=2, steps=400), tmp_path / "run", progress_bar=False)
    rows = read_progress(run.progress_path)
    assert [r["episodes"] for r in rows] == [4, 8]  # an epoch of one cycle: 2 rounds of 2 rollouts
    assert [r["env_steps"] for r in rows] == [200, 400]  # of 50 steps each
    with pytest.raises(ValueError, match="multiple of --num-envs"):
        tiny_config(episodes_per_cycle=3, num_envs=2)


@pytest.mark.slow  # over 20 s; CI runs it (python -m pytest -m slow)
def test_overlapped_rollouts_are_reproducible_and_resume(tmp_path, interrupted_run):
    # 3 cycles per epoch, so that two of each epoch's cycles step while the last one's updates run
    config = tiny_config(num_envs=2, overlap=1, cycles_per_epoch=3, steps=1200)
    a = train(config, tmp_path / "a", progress_bar=False)
    b = train(config, tmp_path / "b", progress_bar=False)
    assert rows_without_wall_clock(a.progress_path) == rows_without_wall_clock(b.progress_path)
    assert (a.dir / "rollouts.csv").read_text() == (b.dir / "rollouts.csv").read_text()
    rows = read_progress(a.progress_path)
    assert [r["episodes"] for r in rows] == [6, 12, 18, 24] and rows[-1]["updates"] == 60
    plain = train(tiny_config(num_envs=2, cycles_per_epoch=3, steps=1200), tmp_path / "plain", progress_bar=False)
    assert rows_without_wall_clock(plain.progress_path) != rows_without_wall_clock(a.progress_path)  # one cycle behind
    interrupted_run(config, tmp_path / "cut")
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    assert rows_without_wall_clock(resumed.progress_path) == rows_without_wall_clock(a.progress_path)


@pytest.mark.slow  # over 20 s; CI runs it (python -m pytest -m slow)
def test_push_with_the_relabelling_and_priority_options_resumes_exactly(tmp_path, interrupted_run):
    config = tiny_config("fetch-push", moved_weight=5.0, relabel_other=0.2, relabel_prob=0.6, steps=400)
    full = train(config, tmp_path / "full", progress_bar=False)
    interrupted_run(config, tmp_path / "cut", epoch=3)
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    assert rows_without_wall_clock(resumed.progress_path) == rows_without_wall_clock(full.progress_path)
    assert all(0 <= r["goal_moved"] <= 1 for r in read_progress(full.progress_path))


@pytest.mark.parametrize("overlap", [0, 1])
def test_random_steps_act_uniformly_then_the_policy_takes_over(tmp_path, overlap):
    import torch

    # no exploration noise: after the random steps every action is the deterministic policy's
    config = tiny_config(random_steps=200, steps=600, noise_eps=0.0, random_eps=0.0, num_envs=2, overlap=overlap)
    run = train(config, tmp_path / "run", progress_bar=False)
    actions = torch.load(run.checkpoint_path, weights_only=False)["buffer"]["arrays"]["actions"]  # (12, 50, 4)
    first, later = np.abs(actions[:4]), np.abs(actions[4:])
    assert abs(first.mean() - 0.5) < 0.05 and (first > 0.9).mean() > 0.05  # uniform on [-1, 1]
    assert later.std() < first.std() / 2  # a young tanh policy, no noise


def test_overlap_steps_the_environments_between_updates_across_epochs(tmp_path, monkeypatch):
    from esm_lite import agent as agent_module

    events = []
    real_step, real_update = train_module.EnvPool.step_async, agent_module.DDPG.update
    monkeypatch.setattr(train_module.EnvPool, "step_async", lambda self, *a: (events.append("step"), real_step(self, *a))[1])
    monkeypatch.setattr(agent_module.DDPG, "update", lambda self, *a: (events.append("update"), real_update(self, *a))[1])
    one = train(tiny_config(num_envs=2, overlap=1, steps=600), tmp_path / "one", progress_bar=False)  # 1 cycle per epoch
    pairs = sum(a == "update" and b == "step" for a, b in zip(events, events[1:]))
    assert pairs >= 5 * 5  # in every cycle but the first, the updates are interleaved with env steps
    # where evaluations happen does not change training, with --overlap too
    three = train(tiny_config(num_envs=2, overlap=1, steps=600, cycles_per_epoch=3), tmp_path / "three", progress_bar=False)
    by_step = {r["env_steps"]: r["updates"] for r in read_progress(one.progress_path)}
    assert all(by_step[r["env_steps"]] == r["updates"] for r in read_progress(three.progress_path))
    with open(one.rollouts_path) as fh, open(three.rollouts_path) as gh:
        drop = lambda rows: [{k: v for k, v in r.items() if k != "epoch"} for r in rows]  # noqa: E731
        assert drop(csv.DictReader(fh)) == drop(csv.DictReader(gh))


def test_a_policy_snapshot_acts_as_the_actor_did_before_the_updates():
    agent = DDPG(10, 3, 4, TrainConfig.for_task("fetch-reach", hidden=16, layers=1))
    rng = np.random.default_rng(0)
    obs, goal = rng.normal(size=(5, 10)), rng.normal(size=(5, 3))
    before, snapshot = agent.act(obs, goal), agent.policy_snapshot()
    for _ in range(3):
        batch = {"obs": rng.normal(size=(32, 10)), "next_obs": rng.normal(size=(32, 10)), "goal": rng.normal(size=(32, 3)),
                 "action": rng.uniform(-1, 1, (32, 4)), "reward": (rng.random(32) < 0.3).astype(np.float32)}
        agent.update(batch)
    assert not np.allclose(agent.act(obs, goal), before)
    np.testing.assert_array_equal(snapshot(obs, goal), before)


def test_overlap_needs_every_rollout_of_a_cycle_in_a_subprocess():
    for kw in (dict(), dict(num_envs=2, episodes_per_cycle=4), dict(num_envs=1, episodes_per_cycle=1)):
        with pytest.raises(ValueError, match="--overlap 1 .* needs --num-envs equal to --episodes-per-cycle"):
            tiny_config(overlap=1, **kw)


def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, interrupted_run):
    full = train(tiny_config(steps=500), tmp_path / "full", progress_bar=False)
    interrupted_run(tiny_config(steps=500), tmp_path / "cut")
    assert len(read_progress(tmp_path / "cut" / "progress.csv")) == 2
    status = json.loads((tmp_path / "cut" / "config.json").read_text())["status"]
    assert status.startswith("interrupted; the checkpoint holds 200 env steps (2 epochs)")
    resumed = train(tiny_config(steps=500), tmp_path / "cut", resume=True, progress_bar=False)
    assert rows_without_wall_clock(resumed.progress_path) == rows_without_wall_clock(full.progress_path)
    assert len(json.loads(resumed.config_path.read_text())["sessions"]) == 2
    assert json.loads(resumed.config_path.read_text())["status"] == "finished"


def test_recorded_command_can_be_typed_again(monkeypatch):
    monkeypatch.setattr(runs_module.sys, "argv", ["/somewhere/esm_lite/__main__.py", "train", "--out", "a b"])
    assert runs_module.invocation() == "python -m esm_lite train --out 'a b'"
    monkeypatch.setattr(runs_module.sys, "argv", ["benchmarks/fig3.py", "--seeds", "3"])
    assert runs_module.invocation() == "python benchmarks/fig3.py --seeds 3"


def test_resume_can_extend_the_budget(tmp_path):
    train(tiny_config(steps=200), tmp_path / "run", progress_bar=False)
    run = train(tiny_config(steps=400), tmp_path / "run", resume=True, progress_bar=False)
    assert [r["env_steps"] for r in read_progress(run.progress_path)] == [100, 200, 300, 400]


def test_existing_run_needs_resume_and_same_settings(tmp_path):
    train(tiny_config(steps=100), tmp_path / "run", progress_bar=False)
    before = (tmp_path / "run" / "progress.csv").read_text()
    with pytest.raises(ValueError, match="pass --resume to continue it, or choose another --out"):
        train(tiny_config(steps=100), tmp_path / "run", progress_bar=False)
    with pytest.raises(ValueError, match="only --steps may change on resume.*to continue it, give its settings \\(--seed 0\\)"):
        train(tiny_config(steps=100, seed=4), tmp_path / "run", resume=True, progress_bar=False)
    with pytest.raises(ValueError, match="drop --resume"):
        train(tiny_config(steps=100), tmp_path / "nothing", resume=True, progress_bar=False)
    assert (tmp_path / "run" / "progress.csv").read_text() == before


def test_run_without_its_checkpoint_is_refused_not_restarted(tmp_path):
    """A cloned run folder has its curves but no checkpoint.pt: continuing it must stop with the
    fix, never silently start again over its stored rows."""
    run = train(tiny_config(steps=200), tmp_path / "run", progress_bar=False)
    run.checkpoint_path.unlink()
    before = run.progress_path.read_text()
    with pytest.raises(ValueError, match="holds 200 env steps but no checkpoint.pt.*rm -r"):
        train(tiny_config(steps=400), tmp_path / "run", resume=True, progress_bar=False)
    assert run.progress_path.read_text() == before
    train(tiny_config(steps=200), tmp_path / "run", resume=True, progress_bar=False)  # nothing to continue: fine


@pytest.mark.slow  # over 20 s; CI runs it (python -m pytest -m slow)
def test_agent_learns_something_on_fetch_reach(tmp_path):
    """A short run must move test success above a random policy's (0 on FetchReach)."""
    run = train(TrainConfig.for_task("fetch-reach", steps=2000, seed=0, updates_per_cycle=40),
                tmp_path / "learn", progress_bar=False)
    assert max(r["test_success"] for r in read_progress(run.progress_path)) >= 0.5


def test_rollouts_csv_records_every_rollout_and_survives_resume(tmp_path, interrupted_run):
    full = train(tiny_config(steps=300), tmp_path / "full", progress_bar=False)
    with open(full.rollouts_path) as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == list(range(6))
    assert {"bg_0", "bg_1", "bg_2", "dg_0", "reached", "length", "epoch"} <= set(rows[0])
    # HER: the behaviour goal is the desired goal
    assert all(r["bg_0"] == r["dg_0"] for r in rows)

    interrupted_run(tiny_config(steps=300), tmp_path / "cut", epoch=2)
    resumed = train(tiny_config(steps=300), tmp_path / "cut", resume=True, progress_bar=False)
    assert resumed.rollouts_path.read_text() == full.rollouts_path.read_text()


def test_target_networks_move_per_update_or_only_per_cycle():
    import torch

    from esm_lite.tasks import get_task
    from esm_lite.train import make_agent

    env = get_task("fetch-reach").make_env()
    rng = np.random.default_rng(0)
    batch = {"obs": rng.normal(size=(32, 10)), "next_obs": rng.normal(size=(32, 10)),
             "goal": rng.normal(size=(32, 3)), "action": rng.uniform(-1, 1, (32, 4)).astype(np.float32),
             "reward": (rng.random(32) < 0.5).astype(np.float32)}
    vector = torch.nn.utils.parameters_to_vector
    for schedule, moves in (("update", True), ("cycle", False)):
        agent = make_agent(tiny_config(target_update=schedule), env)
        before = vector(agent.critic_target.parameters()).clone()
        agent.update(batch)
        assert (not torch.equal(before, vector(agent.critic_target.parameters()))) == moves
        agent.update_targets()  # what the loop calls after each cycle under "cycle"
        assert not torch.equal(before, vector(agent.critic_target.parameters()))


def test_resume_accepts_runs_stored_before_a_setting_existed(tmp_path):
    run = train(tiny_config(steps=100), tmp_path / "old", progress_bar=False)
    record = json.loads(run.config_path.read_text())
    del record["settings"]["target_update"]
    run.config_path.write_text(json.dumps(record))
    train(tiny_config(steps=200), tmp_path / "old", resume=True, progress_bar=False)
    assert len(read_progress(run.progress_path)) == 2


@pytest.mark.parametrize("terminal, top", [(1, 1.0), (0, 50.0)])
def test_td_target_clipped_to_the_return_range(terminal, top):
    import torch

    from esm_lite.tasks import get_task
    from esm_lite.train import make_agent

    agent = make_agent(tiny_config(terminal_on_success=terminal, gamma=0.98), get_task("fetch-reach").make_env())
    with torch.no_grad():
        for p in agent.critic_target.net[-1].parameters():
            p.fill_(0.0)
        agent.critic_target.net[-1].bias.fill_(1e3)  # a wildly optimistic target critic
    rng = np.random.default_rng(0)
    batch = {"obs": rng.normal(size=(8, 10)), "next_obs": rng.normal(size=(8, 10)), "goal": rng.normal(size=(8, 3)),
             "reward": np.array([0, 1] * 4, np.float32)}
    y = agent.td_target(batch).numpy()
    assert agent.max_return == pytest.approx(top)
    np.testing.assert_allclose(y, top)


def test_updates_per_step_follow_the_env_steps(tmp_path):
    """With --updates-per-step the update count tracks the env steps collected, fractions carried."""
    config = TrainConfig.for_task("point-umaze", **{**TINY, "steps": 900, "updates_per_step": 0.3})
    rows = read_progress(train(config, tmp_path / "run", progress_bar=False).progress_path)
    for row in rows:
        assert row["updates"] == int(0.3 * row["env_steps"] + 1e-9)
    assert rows[-1]["updates"] != TINY["updates_per_cycle"] * rows[-1]["episodes"] / config.episodes_per_cycle


def test_eval_every_spaces_evaluations_and_leaves_training_unchanged(tmp_path):
    base = tiny_config("point-umaze", steps=2400, cycles_per_epoch=2)
    by_cycles = train(base, tmp_path / "cycles", progress_bar=False)
    spaced = train(tiny_config("point-umaze", steps=2400, cycles_per_epoch=2, eval_every=500), tmp_path / "steps",
                   progress_bar=False)
    rows = read_progress(spaced.progress_path)
    steps = [r["env_steps"] for r in rows]
    assert all(b - a >= 500 for a, b in zip([0] + steps, steps))  # each epoch holds at least 500 env steps
    assert len(rows) != len(read_progress(by_cycles.progress_path))

    def training(run):  # the training rollouts, without the epoch they fell in
        with open(run.rollouts_path, newline="") as fh:
            return [{k: v for k, v in r.items() if k != "epoch"} for r in csv.DictReader(fh)]
    assert training(spaced) == training(by_cycles)
    assert rows[-1]["updates"] == read_progress(by_cycles.progress_path)[-1]["updates"]


def test_device_auto_is_the_cpu_here_and_cuda_is_refused_without_a_gpu(tmp_path):
    import torch

    from esm_lite.agent import resolve_device
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="--device must be auto, cpu or cuda"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
            train(tiny_config(device="cuda"), tmp_path / "gpu", progress_bar=False)
        assert not (tmp_path / "gpu" / "config.json").exists()  # refused before any work
    a = train(tiny_config(device="cpu"), tmp_path / "cpu", progress_bar=False)
    b = train(tiny_config(device="auto"), tmp_path / "auto", progress_bar=False)
    if not torch.cuda.is_available():
        assert rows_without_wall_clock(a.progress_path) == rows_without_wall_clock(b.progress_path)


def benchmark_module(name: str):
    """benchmarks/NAME.py, imported (the scripts are not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
def test_update_cost_benchmarks_run_on_the_maze_defaults(critic):
    from esm_lite.tasks import get_task

    config = tiny_config("point-smaze", critic=critic)  # the maze defaults: a 16-step TD target
    assert config.n_step == 16
    assert benchmark_module("foundation").update_cost(config, get_task("point-smaze").make_env(), n=3) > 0


@pytest.mark.parametrize("critic,terminal,phi_state,twin_q", [
    ("uvfa", 1, "current", 0), ("uvfa", 0, "current", 0), ("uvfa", 1, "current", 1),
    ("successor", 1, "current", 0), ("successor", 1, "goal", 0), ("successor", 1, "current", 1)])
def test_n_step_target_sums_the_rewards_then_bootstraps(critic, terminal, phi_state, twin_q):
    import torch

    from esm_lite.tasks import get_task
    from esm_lite.train import make_agent

    gamma = 0.9
    settings = dict(critic=critic, terminal_on_success=terminal, gamma=gamma, phi_state=phi_state, twin_q=twin_q)
    one = make_agent(tiny_config(**settings), get_task("fetch-reach").make_env())
    agent = make_agent(tiny_config(**settings, n_step=3), get_task("fetch-reach").make_env())
    agent.load_state_dict(one.state_dict())
    rng = np.random.default_rng(0)
    obs, nxt, goal = (rng.normal(size=(6, k)).astype(np.float32) for k in (10, 10, 3))
    rewards = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 1], [0, 0, 1], [0, 1, 0], [1, 1, 0]], np.float32)
    n_len = np.array([3, 3, 3, 3, 2, 1])  # (rewards past n_len do not count)
    batch = {"obs": obs, "goal": goal, "n_obs": nxt, "n_rewards": rewards, "n_len": n_len}
    with torch.no_grad():
        o_n, g = agent.inputs(nxt, goal)  # the successor critic's phi' sees the state n steps on
        a_n = agent.actor_target(o_n, g)
        q = agent.critic_target(o_n, g, a_n, o_n)
        if twin_q:  # the smaller of the two target critics
            q = torch.minimum(q, agent.critic2_target(o_n, g, a_n, o_n))
        q = q.numpy()
    expected = []
    for r, m, qn in zip(rewards, n_len, q):
        y, alive = 0.0, 1.0
        for k in range(m):
            y += gamma ** k * r[k] * alive
            alive *= (1 - r[k]) if terminal else 1.0
        expected.append(y + gamma ** m * alive * qn)
    top = agent.max_return
    np.testing.assert_allclose(agent.td_target(batch).numpy(), np.clip(expected, 0, top), rtol=1e-5, atol=1e-6)
    # one step of it is Eq. (3)'s target
    single = {"obs": obs, "goal": goal, "next_obs": nxt, "reward": rewards[:, 0]}
    np.testing.assert_allclose(agent.n_step_target({**batch, "n_rewards": rewards[:, :1], "n_len": np.ones(6)}).numpy(),
                               one.td_target(single).numpy(), rtol=1e-6)


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
def test_n_step_runs_train_and_the_next_state_reading_refuses_them(tmp_path, critic):
    run = train(tiny_config("point-umaze", critic=critic, steps=600, n_step=5), tmp_path / "run", progress_bar=False)
    assert len(read_progress(run.progress_path)) >= 1
    with pytest.raises(ValueError, match="--n-step.*--phi-state"):
        tiny_config("point-umaze", critic="successor", phi_state="next", n_step=2).validate()
    from esm_lite.tasks import get_task
    from esm_lite.train import make_agent

    agent = make_agent(tiny_config("point-umaze", critic=critic), get_task("point-umaze").make_env())
    one_step = {"obs": np.zeros((2, 4)), "next_obs": np.zeros((2, 4)), "goal": np.zeros((2, 2)), "reward": np.zeros(2)}
    with pytest.raises(ValueError, match="n_step=config.n_step"):  # the maze default is 16 steps
        agent.td_target(one_step)


def test_a_stored_run_reads_settings_added_since_as_they_were(tmp_path):
    run = train(tiny_config("point-umaze", steps=300, n_step=1), tmp_path / "run", progress_bar=False)
    record = json.loads(run.config_path.read_text())
    del record["settings"]["n_step"]  # a run stored before --n-step existed
    run.config_path.write_text(json.dumps(record))
    assert TrainConfig.for_task("point-umaze").n_step == 16 and run.stored_config().n_step == 1
    from esm_lite.successor import load_run
    assert load_run(run.dir)[0].n_step == 1
    del record["settings"]["noise_beta"]  # and before --noise-beta: white noise
    run.config_path.write_text(json.dumps(record))
    assert TrainConfig.for_task("point-umaze").noise_beta == 1.0 and run.stored_config().noise_beta == 0.0
    assert TrainConfig.for_task("fetch-push").noise_beta == 0.0  # pink noise is a maze default only


def test_exploration_noise_is_coloured_along_the_episode_and_seeded():
    from esm_lite.agent import exploration_noise

    lag_one = {}
    for beta in (0.0, 1.0, 2.0):
        noise = exploration_noise(beta, 64, 400, 2, np.random.default_rng(0))
        assert noise.shape == (400, 64, 2)
        assert np.allclose(noise.std(axis=0).mean(), 1.0, atol=0.1)  # unit variance along each episode
        lag_one[beta] = np.mean([np.corrcoef(noise[:-1, e, 0], noise[1:, e, 0])[0, 1] for e in range(64)])
    assert abs(lag_one[0.0]) < 0.05 < lag_one[1.0] < lag_one[2.0]  # white: independent steps; red: nearly a walk
    pink = exploration_noise(1.0, 200, 400, 2, np.random.default_rng(1))
    across_episodes = np.corrcoef(pink[:, :, 0].T)[np.triu_indices(200, 1)]  # each episode its own series
    assert np.abs(across_episodes).mean() < 0.2 and abs(np.corrcoef(pink[:, :, 0].ravel(), pink[:, :, 1].ravel())[0, 1]) < 0.1
    same = exploration_noise(1.0, 3, 50, 2, np.random.default_rng(7))
    assert np.array_equal(same, exploration_noise(1.0, 3, 50, 2, np.random.default_rng(7)))
    with pytest.raises(ValueError, match="white"):
        exploration_noise(-1.0, 3, 50, 2, np.random.default_rng(7))
    with pytest.raises(ValueError, match="--noise-beta must be >= 0"):
        TrainConfig(noise_beta=-0.5).validate()


def test_act_adds_the_given_noise_draws_scaled_by_noise_eps():
    config = tiny_config(noise_eps=0.1, random_eps=0.0)
    agent = DDPG(obs_dim=3, goal_dim=2, act_dim=2, settings=config, max_action=1.0)
    obs, goal = np.zeros((4, 3), np.float32), np.zeros((4, 2), np.float32)
    noise = np.full((4, 2), 2.0)
    acted = agent.act(obs, goal, np.random.default_rng(0), noise=noise)
    assert np.allclose(acted, np.clip(agent.act(obs, goal) + 0.2, -1, 1), atol=1e-6)
    with pytest.raises(ValueError, match="one draw per action entry"):
        agent.act(obs, goal, np.random.default_rng(0), noise=np.zeros((4, 3)))


@pytest.mark.parametrize("overlap", [0, pytest.param(1, marks=pytest.mark.slow)])  # overlap 1: over 40 s, CI runs it
def test_coloured_noise_runs_are_reproducible_and_resume(tmp_path, interrupted_run, monkeypatch, overlap):
    config = tiny_config("point-umaze", steps=1200, noise_beta=1.0, num_envs=2, overlap=overlap)
    a = train(config, tmp_path / "a", progress_bar=False)
    b = train(config, tmp_path / "b", progress_bar=False)
    assert (a.dir / "rollouts.csv").read_text() == (b.dir / "rollouts.csv").read_text()
    assert rows_without_wall_clock(a.progress_path) == rows_without_wall_clock(b.progress_path)
    interrupted_run(config, tmp_path / "cut", epoch=2)
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    assert rows_without_wall_clock(resumed.progress_path) == rows_without_wall_clock(a.progress_path)
    draws, real = [], train_module.exploration_noise  # every exploring rollout, pending ones too, is coloured

    def counted(*args, **kwargs):
        draws.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(train_module, "exploration_noise", counted)
    run = train(config, tmp_path / "counted", progress_bar=False)
    with open(run.rollouts_path) as fh:
        rollouts = sum(1 for _ in csv.DictReader(fh))
    assert draws and set(draws) == {1.0}
    assert len(draws) == rollouts // 2 + (1 if overlap else 0)  # a draw per round of 2; --overlap starts one more


def test_coloured_noise_carries_a_still_policy_farther_than_white():
    from esm_lite.train import exploration_reach

    white = exploration_reach("point-smaze", 0.0, episodes=8, seed=3)
    red = exploration_reach("point-smaze", 2.0, episodes=8, seed=3)
    assert white.shape == (8,) and white.dtype.kind == "i" and (white >= 0).all()
    assert np.median(red) > np.median(white)
    assert np.array_equal(white, exploration_reach("point-smaze", 0.0, episodes=8, seed=3))
    assert not exploration_reach("point-umaze", 0.0, episodes=2, noise_eps=0.0, random_eps=0.0).any()
    with pytest.raises(ValueError, match="not a maze: use one of point-umaze"):
        exploration_reach("fetch-reach")


