"""The training loop in the shape of Alg. 1.

    for each epoch:
        for each cycle:
            G <- selector.behavior_goals(...)          # Alg. 1 line 3, Alg. 3
            collect one rollout per behaviour goal     # lines 4-9
            updates_per_cycle updates on HER batches   # lines 10-17
        deterministic evaluation on desired goals

A run is written to one folder (``esm_lite.runs``): config.json, progress.csv,
rollouts.csv and checkpoint.pt, rewritten after every epoch. ``resume=True`` continues
from the checkpoint; environment resets are seeded by episode number, so a resumed run gives the
same rows as an uninterrupted one.
"""
from __future__ import annotations

import itertools
import os
import time
from dataclasses import fields
from functools import partial

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

from . import blas
from .agent import DDPG, exploration_noise, explore, psi_spread
from .buffer import EpisodeBuffer, goal_moved
from .config import TrainConfig
from .goals import make_selector
from .runs import COLUMNS, Run, git_commit, invocation, machine_info, read_progress  # noqa: F401 (re-exported)
from .tasks import TASKS, MazeCoverage, Task, get_task, make_task_env
from .utils import set_seed

TRAIN_STREAM, TEST_STREAM, FINAL_STREAM = 0, 1, 2  # seed streams of environment resets (FINAL: final_test)


def reset_seed(seed: int, stream: int, index: int) -> int:
    """The seed of reset number ``index`` of a stream: fixed by (run seed, stream, index)."""
    return int(np.random.SeedSequence([seed, stream, index]).generate_state(1)[0])


class EnvPool:
    """``size`` environments of one task, stepped side by side: in this process, or with
    ``subprocesses`` each in a subprocess of its own (gymnasium's AsyncVectorEnv), so that
    the environments step in parallel on the cores the updates leave. Both give the same
    observations for the same reset seeds and actions."""

    def __init__(self, task: Task, size: int, subprocesses: bool = False):
        self.task, self.size = task, size
        self.probe = task.make_env()  # spaces and time limit, read in this process
        self.max_episode_steps = self.probe.spec.max_episode_steps
        self.observation_space, self.action_space = self.probe.observation_space, self.probe.action_space
        if subprocesses:
            self.vector = gym.vector.AsyncVectorEnv([partial(make_task_env, task.name)] * size, context="spawn")
            self.envs = None
        else:
            self.vector, self.envs = None, [self.probe] + [task.make_env() for _ in range(size - 1)]

    def reset(self, seeds) -> dict:
        """Reset every environment with its seed; observations as arrays (size, ...) per key."""
        if self.vector is not None:
            obs, _ = self.vector.reset(seed=[int(s) for s in seeds])
            return obs
        first = [env.reset(seed=int(s))[0] for env, s in zip(self.envs, seeds)]
        return {k: np.stack([o[k] for o in first]) for k in first[0]}

    def step(self, actions: np.ndarray, active: np.ndarray):
        """One step of the ``active`` environments: (observations, terminated, truncated),
        arrays over all of them; the rows of inactive ones are to be ignored (the subprocesses
        step them too, and nothing is read from them)."""
        self.step_async(actions, active)
        return self.step_wait()

    def step_async(self, actions: np.ndarray, active: np.ndarray) -> None:
        """Start a step: the subprocesses step while this process goes on (in-process
        environments step at ``step_wait``)."""
        if self.vector is not None:
            self.vector.step_async(actions)
        else:
            self._pending = (actions, active)

    def step_wait(self):
        """The result of the step ``step_async`` started, as ``step`` returns it."""
        if self.vector is not None:
            obs, _, terminated, truncated, _ = self.vector.step_wait()
            return obs, terminated, truncated
        actions, active = self._pending
        keys = self.observation_space.spaces
        obs = {k: np.zeros((self.size, *space.shape), np.float64) for k, space in keys.items()}
        terminated, truncated = np.zeros(self.size, bool), np.zeros(self.size, bool)
        for i in np.flatnonzero(active):
            o, _, terminated[i], truncated[i], _ = self.envs[i].step(actions[i])
            for k in keys:
                obs[k][i] = o[k]
        return obs, terminated, truncated

    def close(self) -> None:
        if self.vector is not None:
            try:  # a step may still be in flight (an --overlap run stopped during its updates)
                self.vector.close()
            except Exception:  # noqa: BLE001  (a worker already gone: stop them all)
                self.vector.close(terminate=True)
            self.probe.close()
        else:
            for env in self.envs:
                env.close()


def rollout(pool: EnvPool, task: Task, agent: DDPG, seeds, choose_goals, rng=None, act=None) -> dict:
    """Run one episode in each env of the pool side by side, pursuing the goals
    ``choose_goals(desired, first_obs)`` returns. With ``rng`` the agent explores; without,
    it acts deterministically.

    A rollout ends at the time limit, or, on tasks with ``end_on_success``, at the step
    its goal is reached. Success is the goal being reached at the last step. ``act``
    replaces ``agent.act`` (e.g. ``random_actions`` during ``--random-steps``).
    """
    return InProgress(rollout_steps(pool, task, act or agent.act, seeds, choose_goals, rng,
                                    agent.settings.noise_beta)).finish()


def random_actions(act_dim: int, max_action: float):
    """An ``act`` of uniformly random actions in [-max_action, max_action]^act_dim (the first
    ``--random-steps`` env steps of a run)."""
    return lambda obs, goals, rng, noise=None: rng.uniform(-max_action, max_action, (len(obs), act_dim)).astype(np.float32)


class InProgress:
    """A ``rollout_steps`` generator being driven: started (its goals chosen, its first step
    on the way) when made, ``advance(k)`` k steps further, ``finish()`` its episodes."""

    def __init__(self, steps, episodes: dict | None = None):
        """``episodes``: a rollout already finished (from a checkpoint); ``steps`` is then None."""
        self.steps, self.episodes = steps, episodes
        self.advance()

    def advance(self, k: int = 1) -> None:
        for _ in range(k):
            if self.episodes is not None:
                return
            try:
                next(self.steps)
            except StopIteration as end:
                self.episodes = end.value

    def finish(self) -> dict:
        while self.episodes is None:
            self.advance()
        return self.episodes


def rollout_steps(pool: EnvPool, task: Task, act, seeds, choose_goals, rng=None, noise_beta: float = 0.0):
    """``rollout`` as a generator that yields once per env step, while the environments
    step (in their subprocesses), so that the caller can run updates meanwhile; it returns
    the episodes. ``act(obs, goals, rng)`` chooses the actions (``DDPG.act``, or a
    ``policy_snapshot`` that updates in between do not change); with ``rng`` and
    ``noise_beta`` > 0 it gets ``noise=`` each step's row of an ``exploration_noise`` drawn
    for the whole episode. The goals are chosen at the first ``next``."""
    first = pool.reset(seeds)
    desired = first["desired_goal"].astype(np.float32)
    goals = choose_goals(desired, first["observation"].astype(np.float32))
    E, T = pool.size, pool.max_episode_steps
    obs = np.zeros((E, T + 1, first["observation"].shape[1]), np.float32)
    ag = np.zeros((E, T + 1, desired.shape[1]), np.float32)
    actions = np.zeros((E, T, pool.action_space.shape[0]), np.float32)
    obs[:, 0], ag[:, 0] = first["observation"], first["achieved_goal"]
    length = np.full(E, T)
    active = np.ones(E, bool)
    coloured = exploration_noise(noise_beta, E, T, actions.shape[2], rng) if rng is not None and noise_beta != 0 else None
    for t in range(T):
        actions[:, t] = act(obs[:, t], goals, rng) if coloured is None else act(obs[:, t], goals, rng, noise=coloured[t])
        pool.step_async(actions[:, t], active)
        yield
        o, terminated, truncated = pool.step_wait()
        idx = np.flatnonzero(active)
        obs[idx, t + 1], ag[idx, t + 1] = o["observation"][idx], o["achieved_goal"][idx]
        reached = task.success(ag[idx, t + 1], goals[idx]) if task.end_on_success else np.zeros(len(idx), bool)
        done = idx[reached | terminated[idx] | truncated[idx]]
        length[done], active[done] = t + 1, False
        if not active.any():
            break
    success = task.success(ag[np.arange(E), length], goals)
    return dict(obs=obs, ag=ag, actions=actions, length=length, goals=goals, desired=desired,
                success=success)


def make_agent(config: TrainConfig, env) -> DDPG:
    """The DDPG agent for this config and environment (the critic chosen by ``config.critic``)."""
    space = env.observation_space
    obs_dim, goal_dim = space["observation"].shape[0], space["desired_goal"].shape[0]
    act_dim, max_action = env.action_space.shape[0], float(env.action_space.high[0])
    return DDPG(obs_dim, goal_dim, act_dim, config, max_action)


def rollout_records(epoch: int, first_episode: int, episodes: dict) -> list[dict]:
    """One row per rollout: its number, epoch, length, whether it reached its behaviour
    goal, the behaviour goal (bg_*) and the desired goal (dg_*)."""
    rows = []
    for i, (goal, desired) in enumerate(zip(episodes["goals"], episodes["desired"])):
        row = {"episode": first_episode + i, "epoch": epoch, "length": int(episodes["length"][i]),
               "reached": int(episodes["success"][i])}
        row.update({f"bg_{j}": round(float(x), 5) for j, x in enumerate(goal)})
        row.update({f"dg_{j}": round(float(x), 5) for j, x in enumerate(desired)})
        rows.append(row)
    return rows


def updates_after(config: TrainConfig, steps: int, counters: dict) -> int:
    """Updates after a cycle that collected ``steps`` env steps: ``updates_per_cycle``, or with
    ``updates_per_step`` > 0 that many per step, the fraction carried in ``counters``."""
    if config.updates_per_step <= 0:
        return config.updates_per_cycle
    credit = counters.get("update_credit", 0.0) + config.updates_per_step * steps
    counters["update_credit"] = credit - int(credit)
    return int(credit)


def epoch_ends(config: TrainConfig, cycles: int, steps: int) -> bool:
    """Whether an epoch that has run ``cycles`` cycles and collected ``steps`` env steps ends
    here: after ``cycles_per_epoch`` cycles, or, with ``eval_every`` > 0, once it has
    ``eval_every`` env steps (so that evaluations are evenly spaced in env steps, however
    short the rollouts)."""
    if config.eval_every > 0:
        return steps >= config.eval_every
    return cycles >= config.cycles_per_epoch


def evaluate(test_pool: EnvPool, task: Task, agent: DDPG, seed: int) -> float:
    """Test success: deterministic rollouts on desired goals, the same goals every epoch."""
    seeds = [reset_seed(seed, TEST_STREAM, i) for i in range(test_pool.size)]
    return float(rollout(test_pool, task, agent, seeds, lambda desired, first_obs: desired)["success"].mean())


def exploration_reach(task_name: str, noise_beta: float = 0.0, episodes: int = 10, seed: int = 0,
                      noise_eps: float = 0.2, random_eps: float = 0.3) -> np.ndarray:
    """(episodes,) the farthest maze cell (its path distance from the start cell, as
    ``MazeCoverage``'s ``farthest_cell``) that the achieved goal enters in each of ``episodes``
    rollouts of a policy that outputs 0 under Table II's exploration (``explore``) with noise of
    colour ``noise_beta`` (``exploration_noise``): how far exploration alone carries a policy that
    has not learnt to move, as the failed maze runs' policies (mean |a| about 0.02) have not."""
    task = get_task(task_name)
    if "maze_map" not in task.env_kwargs:
        raise ValueError(f"exploration_reach counts maze cells; {task_name} is not a maze: use one of "
                         + ", ".join(n for n, t in TASKS.items() if "maze_map" in t.env_kwargs))
    pool = EnvPool(task, episodes)
    try:
        rng = np.random.default_rng(seed)
        seeds = [reset_seed(seed, TRAIN_STREAM, i) for i in range(episodes)]
        m, A = float(pool.action_space.high[0]), pool.action_space.shape[0]
        act = lambda obs, goals, rng, noise=None: explore(  # noqa: E731  (the policy's action is 0)
            np.zeros((len(obs), A), np.float32), rng, noise_eps, random_eps, m, noise)
        ran = InProgress(rollout_steps(pool, task, act, seeds, lambda desired, first_obs: desired, rng,
                                       noise_beta)).finish()
    finally:
        pool.close()
    distance = MazeCoverage(task).distance  # path distance of each map cell from the start cell
    cells = [task.maze_cells(ran["ag"][i, : L + 1]) for i, L in enumerate(ran["length"])]
    return np.array([distance[c[:, 0], c[:, 1]].max() for c in cells])


def final_test(task: Task, agent: DDPG, seed: int, episodes: int = 100, pool_size: int = 10) -> np.ndarray:
    """(episodes,) bool: success of the deterministic policy on the desired goals of ``episodes``
    resets from stream FINAL_STREAM, which neither training nor its evaluations use (on Fetch each
    reset draws a new block and goal; on the mazes start and goal are fixed). progress.csv's test
    success is measured on the same ``n_test_episodes`` goals every epoch (a 0.1-coarse measure on
    10 fixed goals); this is the finer, held-out measure of where a run ended
    (``python -m esm_lite evaluate``)."""
    if episodes < 1 or pool_size < 1:
        raise ValueError(f"final test: episodes ({episodes}) and pool size ({pool_size}) must be positive")
    pool = EnvPool(task, min(pool_size, episodes))
    try:
        success = []
        for start in range(0, episodes, pool.size):
            seeds = [reset_seed(seed, FINAL_STREAM, i) for i in range(start, start + pool.size)]
            success.append(rollout(pool, task, agent, seeds, lambda desired, first_obs: desired)["success"])
        return np.concatenate(success)[:episodes].astype(bool)
    finally:
        pool.close()


def train(config: TrainConfig, out: str | os.PathLike, resume: bool = False, progress_bar: bool = True,
          command: str | None = None) -> Run:
    """Train one agent by Alg. 1 and write the run folder ``out``; return the Run.
    ``command`` is recorded as what started it (default: this process's command line)."""
    config.validate()
    blas.require(config.blas)  # the kernels this process runs are those the run asks for
    run = Run(out)
    run.check_can_start(config, resume)
    if resume:
        run.check_can_continue(config.steps)
    # a smaller budget than the run was made with, and fewer steps than it holds (a maze run that
    # ended past its own --steps resumes as it is): on Fetch its buffer would not even fit
    if resume and config.steps < run.stored_settings()["steps"] and run.steps_done() > config.steps:
        raise ValueError(f"the run in {run.dir} already holds {run.steps_done():,} env steps, more than "
                         f"--steps {config.steps:,}: pass --steps {run.steps_done()} or more to continue it "
                         "(a run is never cut back)")
    task = get_task(config.task)
    torch.set_num_threads(config.torch_threads)
    rng = set_seed(config.seed)
    # num_envs 1: the cycle's rollouts side by side in this process; N > 1: in rounds of N, each
    # environment in a subprocess of its own
    probe = task.make_env()  # the time limit, before any subprocess is started
    T = probe.spec.max_episode_steps
    probe.close()
    capacity = config.buffer_size // T
    if not task.end_on_success:  # fixed-length episodes: no more than the budget needs
        capacity = min(capacity, -(-config.steps // T) + config.cycles_per_epoch * config.episodes_per_cycle)
    if capacity < 1:
        raise ValueError(f"--buffer-size {config.buffer_size} holds no episode of {T} steps; raise it")
    pool = EnvPool(task, config.num_envs if config.num_envs > 1 else config.episodes_per_cycle, config.num_envs > 1)
    rounds = config.episodes_per_cycle // pool.size
    test_pool = EnvPool(task, config.n_test_episodes)
    try:
        return _train(config, run, task, rng, pool, test_pool, rounds, capacity, command, resume, progress_bar)
    finally:
        try:
            pool.close()
        finally:
            test_pool.close()


def _train(config, run, task, rng, pool, test_pool, rounds, capacity, command, resume, progress_bar) -> Run:
    """The body of ``train``, with its environment pools made (and closed by ``train``)."""
    agent = make_agent(config, pool.probe)
    random_act = random_actions(agent.act_dim, agent.max_action)  # the first --random-steps env steps
    selector = make_selector(config.goals, config)
    T = pool.max_episode_steps
    space = pool.observation_space
    buffer = EpisodeBuffer(capacity, T, space["observation"].shape[0], space["desired_goal"].shape[0],
                           agent.act_dim)
    counters = {"epoch": 0, "env_steps": 0, "episodes": 0, "updates": 0, "wall_s": 0.0}
    coverage = MazeCoverage(task) if "maze_map" in task.env_kwargs else None
    rows: list[dict] = []
    pending = None  # with --overlap: the next cycle's rollouts, stepping while this cycle's updates run
    state = run.load_checkpoint() if resume else None
    if state is not None:
        agent.load_state_dict(state["agent"])
        buffer.load_state_dict(state["buffer"])
        selector.load_state_dict(state["selector"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        counters, rows = state["counters"], state["rows"]
        if coverage is not None and "visited" in state:
            coverage.visited = state["visited"]
        if state.get("pending") is not None:  # --overlap: rollouts collected before the checkpoint, not yet stored
            pending = InProgress(None, episodes=state["pending"])
    run.write_config(config, counters["wall_s"], "running", command)
    run.write_progress(rows)
    run.truncate_rollouts(counters["episodes"])
    start = time.perf_counter() - counters["wall_s"]
    bar = tqdm(total=config.steps, initial=min(counters["env_steps"], config.steps), unit="step",
               desc=f"{config.task} {config.critic}/{config.goals} seed {config.seed}",
               disable=not progress_bar, dynamic_ncols=True)
    try:  # Alg. 1's epochs until the budget is spent; each epoch ends by writing the run folder
        while counters["env_steps"] < config.steps:
            losses, reached, moved, rollout_rows = [], [], [], []
            epoch_start = counters["env_steps"]
            for cycle in itertools.count():
                if epoch_ends(config, cycle, counters["env_steps"] - epoch_start):
                    break
                cycle_steps = 0
                choose = lambda desired, first_obs: selector.behavior_goals(  # noqa: E731
                    desired, buffer, agent, rng, start_obs=first_obs)
                for _ in range(rounds):
                    if pending is not None:  # with --overlap: stepped during the last cycle's updates
                        episodes, pending = pending.finish(), None
                    else:
                        seeds = [reset_seed(config.seed, TRAIN_STREAM, counters["episodes"] + i) for i in range(pool.size)]
                        act = random_act if counters["env_steps"] < config.random_steps else None
                        episodes = rollout(pool, task, agent, seeds, choose, rng, act)
                    for i, L in enumerate(episodes["length"]):
                        buffer.store_episode(episodes["obs"][i, : L + 1], episodes["ag"][i, : L + 1],
                                             episodes["actions"][i, :L], episodes["goals"][i],
                                             episodes["desired"][i], bool(episodes["success"][i]))
                        agent.obs_norm.update(episodes["obs"][i, : L + 1])
                        seen = [episodes["ag"][i, : L + 1], episodes["goals"][i : i + 1]]
                        if not np.array_equal(episodes["goals"][i], episodes["desired"][i]):
                            seen.append(episodes["desired"][i : i + 1])  # so a far desired goal is not clipped
                        agent.goal_norm.update(np.concatenate(seen))
                        if coverage is not None:
                            coverage.add(episodes["ag"][i, : L + 1])
                    rollout_rows += rollout_records(counters["epoch"] + 1, counters["episodes"], episodes)
                    steps = int(episodes["length"].sum())
                    cycle_steps += steps
                    counters["env_steps"] += steps
                    counters["episodes"] += pool.size
                    reached.extend(episodes["success"].tolist())
                    moved.extend(goal_moved(episodes["ag"], episodes["length"], task.distance_threshold,
                                            task.goal_blocks).tolist())
                    if counters["env_steps"] > bar.total:  # the budget is spent mid-epoch: the epoch runs to its end
                        bar.total = counters["env_steps"]
                        bar.set_description(f"{config.task} {config.critic}/{config.goals} seed {config.seed} "
                                            f"(past --steps {config.steps:,}: finishing the epoch)", refresh=False)
                    bar.update(steps)
                n_updates = updates_after(config, cycle_steps, counters)
                if config.overlap:  # the next cycle's rollouts step while these updates run, with the actor as it is now
                    seeds = [reset_seed(config.seed, TRAIN_STREAM, counters["episodes"] + i) for i in range(pool.size)]
                    # (goals chosen and the first step started here, before any update)
                    act = random_act if counters["env_steps"] < config.random_steps else agent.policy_snapshot()
                    pending = InProgress(rollout_steps(pool, task, act, seeds, choose, rng, config.noise_beta))
                for _ in range(n_updates):
                    batches = [buffer.sample(config.batch_size, rng, config.relabel_prob, task, config.relabel_other,
                                             config.moved_weight, config.n_step)
                               for _ in range(agent.batches_per_update)]
                    losses.append(agent.update(*batches))
                    counters["updates"] += 1
                    if pending is not None:  # one env step per update, so that none waits (steps left over run
                        pending.advance(1)  # at the next cycle's start); by count, so the same rows every run
                if config.target_update == "cycle":
                    agent.update_targets()
            counters["epoch"] += 1
            if pending is not None:  # the next epoch's first rollouts: done before the evaluation, kept in the checkpoint
                pending.finish()
            test_success = evaluate(test_pool, task, agent, config.seed)
            counters["wall_s"] = time.perf_counter() - start
            rows.append({
                **{k: counters[k] for k in ("epoch", "env_steps", "episodes", "updates")},
                "test_success": test_success,
                "behavior_success": float(np.mean(reached)),
                "critic_loss": float(np.mean([l["critic_loss"] for l in losses])) if losses else float("nan"),
                "actor_loss": float(np.mean([l["actor_loss"] for l in losses])) if losses else float("nan"),
                "wall_s": round(counters["wall_s"], 3),
            })
            if agent.successor:  # how much psi varies over the buffer, as Alg. 2 will see it
                x = psi_spread(agent, buffer, rng=np.random.default_rng([config.seed, counters["epoch"]]))
                rows[-1].update(psi_F_p50=round(x["F_p50"], 4), psi_rank=round(x["effective_rank"], 3))
            if coverage is not None:
                rows[-1].update(coverage.row())
            else:
                rows[-1].update(goal_moved=round(float(np.mean(moved)), 4))
            run.save_checkpoint({"agent": agent.state_dict(), "buffer": buffer.state_dict(),
                                 "selector": selector.state_dict(), "rng": rng.bit_generator.state,
                                 "torch_rng": torch.get_rng_state(), "counters": dict(counters), "rows": rows,
                                 "pending": pending.episodes if pending is not None else None,
                                 **({"visited": coverage.visited.copy()} if coverage is not None else {})})
            run.write_progress(rows)
            run.append_rollouts(rollout_rows)
            bar.set_postfix(test_success=f"{test_success:.2f}")
    except BaseException:  # Ctrl-C or an error: the checkpoint holds the last finished epoch
        saved = int(rows[-1]["env_steps"]) if rows else 0
        run.write_config(config, counters["wall_s"], f"interrupted; the checkpoint holds {saved} env steps "
                         f"({len(rows)} epochs): --resume continues from there")
        raise
    finally:
        bar.close()
    run.write_config(config, counters["wall_s"], "finished")
    return run


def config_fields() -> list:
    """The TrainConfig fields, for the command line."""
    return list(fields(TrainConfig))
