"""The settings of a training run: one dataclass, a line of help per field.

``TrainConfig.for_task(task, **overrides)`` starts from these defaults, applies the
task's own defaults (``Task.train_defaults``, like a per-environment hyperparameter
file, then ``Task.critic_defaults`` for the run's critic) and then the caller's
overrides, and checks every value.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields


def _f(default, help: str, **limits):
    return field(default=default, metadata={"help": help, **limits})


@dataclass
class TrainConfig:
    """Settings of one run of Alg. 1 (DDPG settings from Table II)."""

    task: str = _f("fetch-reach", "task short name (see esm_lite.tasks.TASKS)")
    critic: str = _f("uvfa", "critic: uvfa (Fig. 1(a)) or successor (Fig. 1(c), Eq. (2)); fetch-push takes successor by default (esm_lite.tasks), every other task uvfa", choices=("uvfa", "successor"))
    goals: str = _f("her", "behaviour-goal selector (see esm_lite.goals.SELECTORS)")
    steps: int = _f(5000, "budget of environment steps (training rollouts; evaluation not counted); the epoch in which it is spent runs to its end, so a run can end past it by up to one epoch (see --cycles-per-epoch, --eval-every)", low=1)
    seed: int = _f(0, "random seed of networks, exploration, sampling and environment resets", low=0)
    episodes_per_cycle: int = _f(2, "rollouts collected per cycle, stepped side by side", low=1)
    num_envs: int = _f(1, "1: a cycle's rollouts step side by side in this process; N > 1: in rounds of N environments, each in a subprocess of its own (gymnasium's AsyncVectorEnv), so that stepping runs in parallel; --episodes-per-cycle must be a multiple of N, and N = --episodes-per-cycle gives the rows of 1", low=1)
    overlap: int = _f(0, "1: the next cycle's rollouts step in their subprocesses while this cycle's updates run, their behaviour goals chosen and their actions taken with the networks as they were before those updates (one cycle behind, across epochs too; needs --num-envs = --episodes-per-cycle > 1); 0: collect, then update, as Alg. 1", choices=(0, 1))
    cycles_per_epoch: int = _f(10, "cycles per epoch; an evaluation follows each epoch (unless --eval-every is set)", low=1)
    eval_every: int = _f(0, "if > 0: an epoch ends, and evaluation runs, once it has this many env steps, instead of after --cycles-per-epoch cycles (evenly spaced evaluations however short the rollouts; training is unchanged)", low=0)
    updates_per_cycle: int = _f(40, "gradient updates after each cycle's rollouts (unless --updates-per-step is set)", low=0)
    updates_per_step: float = _f(0.0, "if > 0: updates after each cycle in proportion to the env steps it collected (fractions carry over), instead of --updates-per-cycle; for rollouts that end early, as ESM's do", low=0.0)
    batch_size: int = _f(256, "minibatch size (Table II)", low=1)
    buffer_size: int = _f(1_000_000, "replay capacity in transitions (Table I)", low=1)
    relabel_prob: float = _f(0.8, "probability of relabelling a sampled goal with a future achieved goal (HER)", low=0.0, high=1.0)
    moved_weight: float = _f(1.0, "how many times as often minibatches draw episodes whose achieved goal moved farther than delta_g (on Fetch: that moved a block) as the others; a simple energy-based prioritisation (Zhao and Tresp 2018); 1: uniform, as HER", low=0.0, low_open=True)
    relabel_other: float = _f(0.0, "probability of relabelling a sampled goal with the achieved goal of a transition drawn from the whole buffer (spitis/mrl's 'achieved' mix); with --relabel-prob at most 1 in all, the rest keep the behaviour goal", low=0.0, high=1.0)
    hidden: int = _f(256, "width of each hidden layer", low=1)
    layers: int = _f(3, "hidden layers in every network", low=1)
    actor_lr: float = _f(1e-3, "actor learning rate (Table II)", low=0.0, low_open=True)
    critic_lr: float = _f(1e-3, "critic learning rate (Table II)", low=0.0, low_open=True)
    gamma: float = _f(0.98, "discount factor", low=0.0, high=1.0, low_open=True, high_open=True)
    terminal_on_success: int = _f(1, "1: reaching the goal ends the episode in the TD target (returns in [0, 1]); 0: the reward continues, returns in [0, 1/(1-gamma)] (the DDPG+HER baseline's -1/0 reward shifted by 1)", choices=(0, 1))
    n_step: int = _f(1, "TD target over the next n env steps: their rewards (each on the minibatch's goal; with --terminal-on-success 1 the return stops at the first success) plus gamma^n Q' at the state n steps on, fewer where the episode ends first (1: Eq. (3)); a faster backup along long paths, biased by the exploration in those n steps; either critic (the successor critic with --phi-state current or goal)", low=1)
    polyak: float = _f(0.95, "Polyak coefficient of the target networks (Table II)", low=0.0, high=1.0, high_open=True)
    target_update: str = _f("update", "when Polyak averaging runs: after every update, or once per cycle (the DDPG+HER baseline's schedule)", choices=("update", "cycle"))
    # 0.02 is the usual DDPG+HER weight 1.0 of the -1/0 reward rescaled to returns in [0, 1]:
    # Q and its action gradient are (1 - gamma) = 1/50 of theirs. With 1.0 here fetch-push did
    # not learn at all (test success flat at 0.1 for 121k steps, seed 0).
    action_l2: float = _f(0.02, "weight of the actor's action L2 penalty (Table II)", low=0.0)
    random_steps: int = _f(0, "the first env steps of a run taken with uniformly random actions (whole rollouts; spitis/mrl: 10,000 on Fetch); updates run as usual", low=0)
    noise_eps: float = _f(0.2, "std of Gaussian exploration noise, as a fraction of the action range (Table II)", low=0.0)
    noise_beta: float = _f(0.0, "colour of that noise along each episode: its power spectrum falls as 1/f^beta (0: white, a fresh draw per step, Table II; 1: pink, Eberhard et al. 2023; 2: red, close to a random walk; the maze defaults use 1), scaled by noise_eps: each episode's series has unit variance about its own mean, plus a random offset per episode (per-step std about 1.04 for pink, 1.15 for red, measured over 600-step episodes)", low=0.0)
    random_eps: float = _f(0.3, "probability of a uniformly random exploration action (Table II)", low=0.0, high=1.0)
    layer_norm: int = _f(0, "1: a LayerNorm before each hidden ReLU of the critic (psi and phi for the successor critic)", choices=(0, 1))
    twin_q: int = _f(0, "1: TD3's clipped double Q: two critics, the TD target takes the smaller target Q; the actor follows the first", choices=(0, 1))
    target_noise: float = _f(0.0, "std of TD3's target policy smoothing noise on pi'(s') in the TD target, as a fraction of the action range (0: none, as DDPG)", low=0.0)
    successor_dim: int = _f(64, "d, the output size of psi and phi in the successor critic (Eq. (2))", low=1)
    phi_state: str = _f("current", "which state phi sees in the successor critic: current, next (the paper's notation), or goal (none: phi(g), this repository's variant); see agent.py", choices=("current", "next", "goal"))
    unit_features: int = _f(1, "1: psi and phi on the unit sphere, Q a cosine (stable); 0: the raw inner product (diverged here)", choices=(0, 1))
    grad_clip: float = _f(1.0, "norm bound of each successor block's one-step gradient (the constrained update, Sec. V-B); with --clip-uvfa 1, of the UVFA critic's step too", low=0.0, low_open=True)
    # the two settings of a matched Fig. 3: the same gradient bound and the same samples for both critics
    clip_uvfa: int = _f(0, "1: the UVFA critic's gradient (both critics' together with --twin-q) is clipped to norm --grad-clip before each step, as each successor block's is; 0: not clipped, as in DDPG+HER (every run stored before this setting)", choices=(0, 1))
    successor_batches: int = _f(2, "minibatches per successor update: 2, psi and phi each step on a minibatch of its own (Alg. 1 lines 12-17); 1: both on the same one, the samples a UVFA update sees (fetch-push's default with the successor critic)", choices=(1, 2))
    # the factors of a matched Fig. 3, one at a time (docs/results/fig3.md); each default keeps today's runs
    critic_hidden: int = _f(0, "width of the critic's hidden layers (0: --hidden); 386 gives the UVFA critic on fetch-push about the successor critic's 311k parameters", low=0)
    uvfa_output: str = _f("linear", "the UVFA critic's online output: linear (unbounded, as DDPG+HER) or sigmoid (Q = max_return * sigmoid, bounded like the successor's cosine)", choices=("linear", "sigmoid"))
    uvfa_groups: int = _f(1, "2: the UVFA critic's layers in two halves, each with its own Adam and its own gradient bound --grad-clip, stepped in turn on the same minibatch and target, as the successor critic's psi and phi; 1: one step", choices=(1, 2))
    successor_joint: int = _f(0, "1: psi and phi of the successor critic in one Adam step on one gradient, bounded together by --grad-clip (needs --successor-batches 1); 0: two steps in turn, as Alg. 1", choices=(0, 1))
    # a speed setting that changes the numbers (docs/results/speed.md); its default keeps every stored run's rows
    precision: str = _f("fp32", "arithmetic of each update (losses, targets, gradients): fp32, as every stored run; bf16: torch.autocast, the matrix products in bfloat16 (faster where the CPU has bf16 instructions, e.g. avx512_bf16; changes the numbers)", choices=("fp32", "bf16"))
    blas: str = _f("default", "the float32 matrix-product kernels of MKL (torch's BLAS on x86): default, those MKL picks for the CPU, as every stored run; avx512: its AVX-512 kernels, which MKL did not pick on the development machine's AMD EPYC (there about 2x faster products; the command restarts itself with them; the numbers differ from their last bits on, so a seed's curve is another sample; esm_lite.blas)", choices=("default", "avx512"))
    n: int = _f(128, "ESM: transitions sampled for the similarity matrix F (Alg. 2 line 1; Table I scope 32-256)", low=1)
    k: int = _f(16, "ESM: size of the diverse transition set U (Alg. 2 line 6; Table I scope 8-32)", low=1)
    k_g: int = _f(4, "ESM: behaviour goals kept per selection (Eq. (6); Table I scope 2-16)", low=1)
    n_g: int = _f(256, "ESM/OMEGA: achieved goals sampled as candidates (Alg. 2 line 7)", low=1)
    selector_warmup: int = _f(10, "episodes in the buffer before a selector leaves the desired goals (Alg. 3 line 4)", low=0)
    n_test_episodes: int = _f(10, "deterministic evaluation episodes on desired goals after each epoch", low=10)
    device: str = _f("auto", "where the networks run: auto (a CUDA GPU where torch sees one, else the CPU), cpu or cuda", choices=("auto", "cpu", "cuda"))
    torch_threads: int = _f(1, "torch CPU threads (results are reproducible for a fixed value)", low=1)

    @classmethod
    def for_task(cls, task: str, **overrides) -> "TrainConfig":
        """Defaults, then the task's defaults, then ``overrides`` (None values are ignored).
        The task's defaults for one critic (``Task.critic_defaults``, e.g. fetch-push's one
        successor minibatch) apply only when that is the run's critic, given or by default."""
        from .tasks import get_task

        spec = get_task(task)
        overrides = {k: v for k, v in overrides.items() if v is not None}
        values = dict(spec.train_defaults)
        critic = overrides.get("critic", values.get("critic", cls.critic))
        values.update(spec.critic_defaults.get(critic, {}))
        values.update(overrides)
        unknown = set(values) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown settings {sorted(unknown)}; known: {[f.name for f in fields(cls)]}")
        config = cls(task=task, **values)
        config.validate()
        return config

    def validate(self) -> None:
        """Refuse impossible values with a message that names the setting and its range."""
        from .goals import SELECTORS
        from .tasks import get_task
        from .utils import unknown_name

        get_task(self.task)
        if self.goals not in SELECTORS:
            raise ValueError(unknown_name("--goals", self.goals, SELECTORS))
        for f in fields(self):
            value, m = getattr(self, f.name), f.metadata
            if "choices" in m and value not in m["choices"]:
                raise ValueError(f"--{_flag(f.name)} must be one of {', '.join(m['choices'])}, got {value!r}")
            if "low" in m and (value < m["low"] or (m.get("low_open") and value == m["low"])):
                raise ValueError(f"--{_flag(f.name)} must be {'>' if m.get('low_open') else '>='} {m['low']}, got {value}")
            if "high" in m and (value > m["high"] or (m.get("high_open") and value == m["high"])):
                raise ValueError(f"--{_flag(f.name)} must be {'<' if m.get('high_open') else '<='} {m['high']}, got {value}")
        if self.critic == "successor" and self.unit_features and not self.terminal_on_success:
            raise ValueError("the successor critic with --unit-features 1 gives Q in [-1, 1], which cannot hold "
                             "returns up to 1/(1-gamma): use --terminal-on-success 1, or --unit-features 0")
        if self.episodes_per_cycle % self.num_envs:
            raise ValueError(f"--episodes-per-cycle ({self.episodes_per_cycle}) must be a multiple of --num-envs "
                             f"({self.num_envs}): a cycle's rollouts run in rounds of --num-envs environments")
        if self.overlap and not 1 < self.num_envs == self.episodes_per_cycle:
            raise ValueError(f"--overlap 1 steps a cycle's rollouts in subprocesses while the updates run: it needs "
                             f"--num-envs equal to --episodes-per-cycle ({self.episodes_per_cycle}) and above 1, "
                             f"got --num-envs {self.num_envs}")
        if self.clip_uvfa and self.critic != "uvfa":
            raise ValueError("--clip-uvfa 1 bounds the UVFA critic's gradient; the successor critic's blocks are "
                             "bounded by --grad-clip already: drop --clip-uvfa, or use --critic uvfa")
        if self.n_step > 1 and self.critic == "successor" and self.phi_state == "next":
            raise ValueError("--n-step > 1 with --phi-state next would need phi at the state after s_(t+n), "
                             "which the n-step minibatch does not carry (the maze defaults set --n-step 16): use "
                             "--phi-state current or goal, or --n-step 1")
        if self.successor_batches != 2 and self.critic != "successor":
            raise ValueError("--successor-batches sets the successor critic's minibatches per update; the UVFA "
                             "critic takes one: drop it, or use --critic successor")
        if (self.uvfa_output != "linear" or self.uvfa_groups != 1) and self.critic != "uvfa":
            raise ValueError("--uvfa-output and --uvfa-groups shape the UVFA critic: drop them, or use --critic uvfa")
        if self.uvfa_output == "sigmoid" and not self.terminal_on_success:
            raise ValueError("--uvfa-output sigmoid bounds Q to [0, 1], the return range of --terminal-on-success 1: "
                             "use --terminal-on-success 1, or --uvfa-output linear")
        if self.uvfa_groups == 2 and self.twin_q:
            raise ValueError("--uvfa-groups 2 splits one UVFA critic's layers; with --twin-q 1 there are two critics: "
                             "use --twin-q 0, or --uvfa-groups 1")
        if self.successor_joint and (self.critic != "successor" or self.successor_batches != 1):
            raise ValueError("--successor-joint 1 steps psi and phi together on one minibatch: it needs "
                             "--critic successor and --successor-batches 1")
        if self.relabel_prob + self.relabel_other > 1 + 1e-12:
            raise ValueError(f"--relabel-prob ({self.relabel_prob}) + --relabel-other ({self.relabel_other}) "
                             "must not exceed 1: they are shares of one minibatch")
        if self.k > self.n:
            raise ValueError(f"--k ({self.k}) must not exceed --n ({self.n}): U is a subset of the n sampled transitions")
        if self.goals.startswith("esm") and self.critic != "successor":
            raise ValueError("--goals esm scores goals with psi and phi of the successor critic: "
                             "use it with --critic successor")
        if self.k_g > self.n_g:
            raise ValueError(f"--k-g ({self.k_g}) must not exceed --n-g ({self.n_g}): the goals are chosen among n_g candidates")

    def to_dict(self) -> dict:
        return asdict(self)


# A matched comparison of the critics (Fig. 3, python -m esm_lite reproduce fig3-matched): each critic's
# setting that gives both the same gradient bound (--grad-clip: on the UVFA critic's whole gradient,
# on each successor block's in its own step) and the same samples per update (one minibatch)
MATCHED = {"uvfa": {"clip_uvfa": 1}, "successor": {"successor_batches": 1}}


def _flag(name: str) -> str:
    return name.replace("_", "-")
