"""Training configuration: the groups of TorchRL's recipes (env / collector / loss / optim / logger).

Defaults are the paper's grid setting (Section V.B: p_expert 0.5, r~ 0.4, query failure 0.1, depth
2..4, 200-step episodes) and LTL2Action's PPO hyperparameters (shared/notes/ltl2action.md: 16 envs x
128 steps, minibatch 256, 4 epochs, Adam 3e-4 eps 1e-8, discount 0.94, GAE lambda 0.95, clip 0.2 with
the value loss clipped too, entropy 0.01, value coefficient 0.5, grad-norm clip 0.5, no advantage
normalisation). The discount 0.94 applies per own decision of each actor (``loss.discount``), which is
what it meant in LTL2Action (one decision per move). :func:`from_dict` rejects any key it does not know.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import torch

from ..env_options import PipeOptions

__all__ = [
    "CollectorConfig",
    "ConfigError",
    "EnvConfig",
    "LoggerConfig",
    "LossConfig",
    "OptimConfig",
    "TrainConfig",
    "compose_recipe",
    "from_dict",
    "to_dict",
]


class ConfigError(ValueError):
    """A configuration key or value is not valid."""


@dataclass
class EnvConfig(PipeOptions):
    """The env group: the stack's settings with their defaults from :class:`~laqbl_rl.env_options.EnvOptions`
    (``max_steps``, ``depth``, ``task_sampler``, ``detector``, ``p_expert``, ``p_high``, ``p_low``,
    ``query_failure_prob``, ``bonus``, ``max_support``, ``max_nodes``, ``new_map_each_episode``) and
    :class:`~laqbl_rl.env_options.PipeOptions` (``render``, ``num_workers``: pipe only), plus:"""

    name: str = "grid"  #: grid | pipe
    num_envs: int = 16  #: envs stepped together in the collector's batched env
    #: the bonus gate (beyond the paper: README "The bonus schedule", training.bonus_gate): the schedule's
    #: clock runs only while P(wrong | through) with an Expert, pooled over the last bonus_gate_window updates,
    #: is <= bonus_gate; null: the clock is the frame count. Needs env.bonus_start and
    #: collector.async_collection=false (the trainer sets the clock of the env it collects with)
    bonus_gate: float | None = None
    bonus_gate_window: int = 50  #: updates pooled by the bonus gate
    #: the seed the fixed training map is drawn from (null: the run's ``seed``, the default); set it to train
    #: several seeds on one map (replicates on a map, docs/reactivity_log.md). Not with new_map_each_episode
    map_seed: int | None = None


@dataclass
class CollectorConfig:
    frames_per_batch: int = 2048  #: 16 envs x 128 steps
    total_frames: int = 20_000_000  #: LTL2Action's letter-grid budget
    #: collect in a worker process while the update runs here (both cores; at most one update of
    #: policy lag: trainer.make_collector); false: collect and update in turn in one process
    async_collection: bool = True
    #: guided switches (beyond the paper, a training aid: README "Guided switches", training.guided): the share
    #: of the episodes with a Beginner ab reading whose first moves after it the scripted reactive policy makes
    #: (those moves are left out of the action actor's PPO loss); 0: off, the paper's training
    guided_switch_prob: float = 0.0
    guided_switch_max_moves: int = 6  #: prefix mode: a guided episode's guided moves, uniform in 1..this
    #: ``prefix``: the script makes the first 1..guided_switch_max_moves moves after the reading; ``backward``:
    #: all but the path's last l moves, l uniform in 0..L, where L grows linearly from 0 to
    #: guided_switch_leave_moves over guided_switch_leave_frames frames (the chain learned from its end)
    guided_switch_mode: str = "prefix"
    guided_switch_leave_moves: int = 16  #: backward mode: L's final value (moves left to the agent)
    guided_switch_leave_frames: int = 300_000  #: backward mode: the frames over which L grows to it
    #: how the script walks: ``direct`` (rows, then columns, over any cell) | ``clear`` (round every cell with an
    #: event but the target's: the agent's query policy runs on each cell walked; policies.scripted)
    guided_switch_route: str = "direct"
    #: which ab readings start a guided switch: ``beginner`` (largest weight below 0.9) | ``any`` (an Expert's
    #: too: the script then walks the favoured branch, the reactive policy's continuation)
    guided_switch_after: str = "beginner"
    #: backward mode's l counts the moves to: ``event`` (the next event of the script's plan: after a Beginner
    #: reading on the Fig. 5 task, ``l``) | ``goal`` (the disjunct's end: ``l``, then ``c``; training.guided)
    guided_switch_leave_from: str = "event"
    #: guided approaches (training.guided): the share of episodes whose walk to the nearest ab cell the script
    #: makes, all but its last l moves, l uniform in 0..L_a, L_a growing linearly from 0 to
    #: guided_approach_leave_moves over guided_approach_leave_frames frames; 0: off
    guided_approach_prob: float = 0.0
    guided_approach_leave_moves: int = 8
    guided_approach_leave_frames: int = 300_000
    #: the frame count from which the guides (switches and approaches) start no new walk, so that the agent makes
    #: every choice itself (walks under way finish); 0: guide throughout. Backward mode's L caps the moves left
    #: to the agent, so without a stop the agent never makes a choice whose path is longer than L itself
    #: (docs/reactivity_log.md, "Sixteen tasks over seeds, and the gap task by task")
    guided_stop_frames: int = 0
    #: task priority (beyond the paper, a training aid: README "Task priority", training.task_priority): draw each
    #: episode's task of a fixed set (env.task_sampler=grid_subset_<n>) in proportion to how little the agent's
    #: choice after an ab reading follows the reading on it; this is T, the temperature of the weights (small:
    #: concentrated on the tasks with the smallest reactive gap); null: uniform draws, the paper's training
    task_priority_temperature: float | None = None
    task_priority_uniform: float = 0.2  #: rho: the share of episodes still drawn uniformly (every task keeps rho/n)
    task_priority_window: int = 50  #: the switch counts' decay, as an effective window in updates
    task_priority_start: int = 0  #: the frame count from which the weights are applied (counted from the start)
    task_priority_prior_episodes: float = 5.0  #: m: pseudo-episodes shrinking a sparsely measured task's gap to 0


@dataclass
class LossConfig:
    gamma: float = 0.99  #: per own decision (``discount``); LTL2Action: 0.94 (README, "The objective check")
    #: per_decision: each actor discounts by gamma per own decision (rewards within the interval
    #: undiscounted); per_step: by gamma per env step (training.advantage has the maths)
    discount: str = "per_decision"
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    clip_value: bool = True
    entropy_coeff: float = 0.01
    critic_coeff: float = 0.5
    normalize_advantage: bool = False
    epochs: int = 4
    minibatch_size: int = 256
    #: the query actor pi^q's own value of these two (null: the same as the action actor's, the paper: one
    #: PPO setting for both); beyond the paper (README, "Per-actor settings of the query policy")
    query_normalize_advantage: bool | None = None
    query_entropy_coeff: float | None = None
    #: the policy loss: ``clip`` (the paper's and LTL2Action's clipped surrogate, ``clip_epsilon``) or ``kl``
    #: (beyond the paper: the PPO paper's adaptive KL penalty, TorchRL's ``KLPENPPOLoss``: the surrogate minus
    #: beta KL(old || new), beta doubled / halved when the KL is above 1.5 / below 1/1.5 of ``kl_target``;
    #: docs/reactivity_log.md, "Where PPO's steps go"). ``clip_epsilon`` still clips the value loss (``clip_value``)
    policy_loss: str = "clip"
    kl_target: float = 0.01
    kl_beta: float = 1.0  #: the penalty's starting coefficient
    #: weight each decision's loss terms by 1 + c H(b) (H: the entropy of the belief weights, in nats; 0 for a
    #: single formula, ln 2 = 0.69 for 0.5/0.5), normalised to mean 1 per minibatch; beyond the paper
    #: (docs/reactivity_log.md, "Where PPO's steps go": the decisions under an uncertain belief are few). 0: unweighted
    uncertainty_weight: float = 0.0
    #: c of the imitation term on the guides' moves, weighted by their positive advantage (beyond the paper:
    #: training.guide_imitation, README "Imitating the guides where they do better"); needs the guides. 0: off
    guide_imitation_coeff: float = 0.0


POLICY_LOSSES = ("clip", "kl")
GUIDED_SWITCH_MODES = ("prefix", "backward")
GUIDED_AFTER = ("beginner", "any")  #: training.guided.GUIDED_AFTER
GUIDED_ROUTES = ("direct", "clear")  #: policies.scripted.ROUTES (config stays free of the policies' imports)
GUIDED_LEAVE_FROM = ("event", "goal")  #: training.guided.GUIDED_LEAVE_FROM
OPTIMIZERS = ("adam", "sgd")


@dataclass
class OptimConfig:
    #: ``adam`` (the paper's, LTL2Action's) or ``sgd`` (plain gradient steps of size ``lr``, with ``momentum``;
    #: beyond the paper: docs/reactivity_log.md, "Where PPO's steps go")
    name: str = "adam"
    lr: float = 3e-4
    momentum: float = 0.0  #: sgd only
    eps: float = 1e-8
    max_grad_norm: float = 0.5
    #: the query policy's own Adam learning rate (beyond the paper; README, "Per-actor settings of the query
    #: policy"); null: ``lr``, the paper's one setting for both. 0 holds pi^q (and its critic) fixed
    query_lr: float | None = None
    #: the learning rate of the second actor heads of ``model.uncertain_head`` (beyond the paper); null: the
    #: actor's own. Adam scales every parameter's step to ~lr, so a head that only the rare uncertain decisions
    #: train moves as far per update as the shared one; this sets its step apart
    uncertain_head_lr: float | None = None
    #: how every group's lr changes with the frames done (beyond the paper, whose lr is constant):
    #: ``constant`` | ``linear`` | ``cosine`` (training.lr_schedule, README "A learning rate that falls")
    lr_schedule: str = "constant"
    lr_anneal_start: int = 0  #: frames before the lr starts to fall (a branch from a plateau: its frames)
    #: frames over which it falls to lr_final_factor * its own lr (required > 0 for linear / cosine; a setting of
    #: its own, not collector.total_frames, which a staged run raises stage by stage)
    lr_anneal_frames: int | None = None
    lr_final_factor: float = 0.1  #: the factor on every group's lr from lr_anneal_start + lr_anneal_frames on


@dataclass
class ModelConfig:
    #: append the belief's largest weight to each policy's features (beyond the paper's Eq. 4: README,
    #: "Ladder, rung 1, over seeds and maps"); false: the paper's trunk concat(CNN(s), e_b)
    belief_confidence: bool = False
    #: also feed each policy the heaviest belief branch's own embedding f(x_top) next to e_b (beyond the paper:
    #: README, "The most likely branch's embedding"); false: the paper's e_b alone
    top_branch_feature: bool = False
    #: also feed each policy f(mean of the support's root features): every branch with positive belief at one
    #: weight, the light ones that a query can end the episode with included (beyond the paper: README,
    #: "Every branch at one weight"); false: the paper's e_b alone
    support_feature: bool = False
    #: a second actor head, in each policy, for the decisions whose belief's largest weight is below this value
    #: (e.g. 0.75: the states after a Beginner reading); beyond the paper (README, "Training"); needs
    #: model.belief_confidence=true. null: one head, the paper's
    uncertain_head: float | None = None
    #: each critic also reads f(x_truth), the embedding of the hidden psi_truth (keys.TRUTH_SLOT), which only
    #: the training may know (the reward already depends on it): an asymmetric actor-critic, beyond the paper
    #: (README, "A critic that knows the truth"). The actors never read it; evaluation does not need it
    privileged_critic: bool = False


@dataclass
class LoggerConfig:
    backend: str = "csv"  #: csv | tensorboard | none
    log_dir: str = "runs"
    exp_name: str = ""  #: default: "<env>_<method>_seed<seed>"
    log_interval: int = 1  #: updates between log lines
    checkpoint_interval: int = 10  #: updates between checkpoints (one is always written at the end)
    progress_bar: bool = True
    #: start over in a run folder that already holds a run (its old folder is moved aside to
    #: <run name>.old-<time> first); without it, training there needs resume=true (see training.run_dir)
    overwrite: bool = False


@dataclass
class TrainConfig:
    seed: int = 0
    method: str = "ours"  #: ours | ltl2action | regular_query | query_action
    threads: int = 1  #: torch intra-op threads (the collector and the update share the machine's cores)
    #: where the PPO update runs: ``cpu`` (default, the tested path) or ``cuda`` / ``cuda:N``. The models are
    #: trained there; the envs, the belief and the collector's copy of the policy stay on the CPU, and the
    #: trained weights are copied back to that copy after every update (trainer.train)
    device: str = "cpu"
    resume: bool = False  #: continue from <log_dir>/<exp_name>/checkpoint.pt
    #: warm start: the model weights of this checkpoint (another run's checkpoint.pt, same method, env and
    #: model settings) initialise a new run, e.g. a curriculum from the ladder's rung 2 to rung 3; frames,
    #: optimizer state and the run folder start fresh. A resumed run continues from its own checkpoint.
    init_from: str = ""
    #: branch: a new run continues this checkpoint (another run's checkpoint.pt) in full: its weights, optimizer
    #: state, frame and update counts, RNG state and bonus gate, so with the source's seed and env settings the new
    #: run's first episodes are the ones the source would have drawn on resuming. Its own config may differ from
    #: the checkpoint's in anything but the method, env name, observation view (``env.agent_centric``),
    #: ``model.*``, ``optim.name`` and whether ``optim.uncertain_head_lr`` is set: a paired test of a lever from a
    #: shared trunk (run_dir.branch_state). The folder is new; resume=true later continues its own checkpoint.
    branch_from: str = ""
    env: EnvConfig = field(default_factory=EnvConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)

    @property
    def training_map_seed(self) -> int:
        """The seed of the fixed map the run trains on (``env.map_seed``, else ``seed``)."""
        return self.seed if self.env.map_seed is None else self.env.map_seed

    @property
    def run_name(self) -> str:
        return self.logger.exp_name or f"{self.env.name}_{self.method}_seed{self.seed}"

    def validate(self) -> TrainConfig:
        from ..envs.factory import METHODS

        if self.method not in METHODS:
            raise ConfigError(f"method={self.method!r} is unknown; choose one of {METHODS}")
        if self.env.name not in ("grid", "pipe"):
            raise ConfigError(f"env.name={self.env.name!r} is unknown; choose grid or pipe")
        for name, value in (("env.num_envs", self.env.num_envs),
                            ("collector.frames_per_batch", self.collector.frames_per_batch),
                            ("loss.epochs", self.loss.epochs), ("loss.minibatch_size", self.loss.minibatch_size),
                            ("collector.total_frames", self.collector.total_frames),
                            ("logger.log_interval", self.logger.log_interval),
                            ("logger.checkpoint_interval", self.logger.checkpoint_interval)):
            if value < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}")
        if self.collector.frames_per_batch % self.env.num_envs:
            raise ConfigError(f"collector.frames_per_batch ({self.collector.frames_per_batch}) must be a multiple "
                              f"of env.num_envs ({self.env.num_envs})")
        if self.env.render not in ("live", "cache"):
            raise ConfigError(f"env.render={self.env.render!r}: choose live or cache")
        if self.env.name == "pipe" and self.env.new_map_each_episode:
            raise ConfigError("env.new_map_each_episode=true: the pipe env's layout is fixed")
        if self.env.map_seed is not None:
            if self.env.name == "pipe":
                raise ConfigError("env.map_seed: the pipe env's layout is fixed (set env.map_seed=null)")
            if self.env.new_map_each_episode:
                raise ConfigError("env.map_seed fixes one training map; it cannot be combined with "
                                  "env.new_map_each_episode=true (set env.map_seed=null)")
        if not 0.0 <= self.env.light_query_veto <= 1.0:
            raise ConfigError(f"env.light_query_veto={self.env.light_query_veto}: a belief weight in [0, 1] "
                              "(0: off, the paper's semantics; 0.5 voids readings that complete a branch below 0.5)")
        if self.env.name == "pipe" and self.env.random_start:
            raise ConfigError("env.random_start=true: the pipe env starts at its fixed start cell (grid only)")
        if not 0.0 <= self.env.near_uncertain_start <= 1.0:
            raise ConfigError(f"env.near_uncertain_start={self.env.near_uncertain_start}: a probability in [0, 1] "
                              "(0: every episode starts at the centre, the paper's start)")
        if self.env.name == "pipe" and self.env.near_uncertain_start > 0:
            raise ConfigError("env.near_uncertain_start > 0: the pipe env starts at its fixed start cell (grid only)")
        if self.env.name == "pipe" and self.env.agent_centric:
            raise ConfigError("env.agent_centric=true: the pipe's observation is its hand camera's image (grid only)")
        if self.env.name == "pipe" and self.env.num_workers > 0 and self.collector.async_collection:
            raise ConfigError("env.num_workers > 0 (render processes) needs collector.async_collection=false: "
                              "the collector's worker process cannot start render processes of its own")
        if self.env.num_workers < 0:
            raise ConfigError(f"env.num_workers must be >= 0, got {self.env.num_workers}")
        if self.env.detector == "cnn":  # the learned camera detector: its checkpoint is checked here, at the door
            if self.env.name != "pipe":
                raise ConfigError("env.detector=cnn (the learned camera detector) classifies the pipe's hand-camera "
                                  "images: it needs env.name=pipe")
            from ..envs.pipe_factory import cnn_detector

            try:
                cnn_detector(self.env.detector_checkpoint, self.env.p_expert, 0)
            except (ValueError, FileNotFoundError) as e:
                raise ConfigError(f"env.detector=cnn: {e}") from None
        if self.model.uncertain_head is not None:
            if not 0.0 < self.model.uncertain_head <= 1.0:
                raise ConfigError(f"model.uncertain_head={self.model.uncertain_head} must be in (0, 1] (the belief "
                                  "weight below which the second head decides), or null for one head")
            if not self.model.belief_confidence:
                raise ConfigError("model.uncertain_head gates each actor head on the belief's largest weight, the "
                                  "trunk's confidence feature: set model.belief_confidence=true too")
        check_device(self.device, present=False)  # the name; train() checks the machine has it
        if self.branch_from and self.init_from:
            raise ConfigError("init_from and branch_from both set: init_from starts a run from a checkpoint's weights "
                              "alone (fresh optimizer, frames from 0), branch_from continues it in full; choose one")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0 (it seeds the map, the episodes and torch), got {self.seed}")
        for name, value in (("env.p_expert", self.env.p_expert), ("env.p_high", self.env.p_high),
                            ("env.p_low", self.env.p_low), ("env.query_failure_prob", self.env.query_failure_prob)):
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} is a probability: it must be in [0, 1], got {value}")
        if self.env.bonus < 0:
            raise ConfigError(f"env.bonus (r~, paid when the truth completes the uncertain disjunct) must be >= 0, "
                              f"got {self.env.bonus}")
        if self.env.bonus_start is not None and (self.env.bonus_start < 0 or self.env.bonus_anneal_frames < 1):
            raise ConfigError(f"env.bonus_start={self.env.bonus_start} (r~ at frame 0 of the bonus schedule) needs "
                              f"env.bonus_start >= 0 and env.bonus_anneal_frames >= 1, the frames over which r~ goes "
                              f"to env.bonus (got {self.env.bonus_anneal_frames}); or env.bonus_start=null")
        if self.env.bonus_start is None and self.env.bonus_anneal_frames != 0:
            raise ConfigError(f"env.bonus_anneal_frames={self.env.bonus_anneal_frames} without env.bonus_start: set "
                              "env.bonus_start (r~ at frame 0), or env.bonus_anneal_frames=0")
        if self.env.bonus_gate is not None:
            if not 0.0 <= self.env.bonus_gate <= 1.0:
                raise ConfigError(f"env.bonus_gate is a probability (the largest P(wrong | through) at which the "
                                  f"bonus schedule runs): it must be in [0, 1], got {self.env.bonus_gate}")
            if self.env.bonus_start is None:
                raise ConfigError("env.bonus_gate gates the bonus schedule: set env.bonus_start and "
                                  "env.bonus_anneal_frames too, or env.bonus_gate=null")
            if self.collector.async_collection:
                raise ConfigError("env.bonus_gate needs collector.async_collection=false: the trainer sets the "
                                  "schedule's clock on the env it collects with, which a worker process's copy "
                                  "is not")
            if self.env.bonus_gate_window < 1:
                raise ConfigError(f"env.bonus_gate_window (updates pooled) must be >= 1, got "
                                  f"{self.env.bonus_gate_window}")
        if self.collector.guided_switch_prob or self.collector.guided_approach_prob:
            for name in ("guided_switch_prob", "guided_approach_prob"):
                if not 0.0 <= getattr(self.collector, name) <= 1.0:
                    raise ConfigError(f"collector.{name}={getattr(self.collector, name)}: a probability in [0, 1] "
                                      "(0: off, the paper's training)")
            if self.collector.guided_switch_mode not in GUIDED_SWITCH_MODES:
                raise ConfigError(f"collector.guided_switch_mode={self.collector.guided_switch_mode!r} is unknown; "
                                  f"choose one of {GUIDED_SWITCH_MODES}")
            if self.collector.guided_switch_route not in GUIDED_ROUTES:
                raise ConfigError(f"collector.guided_switch_route={self.collector.guided_switch_route!r} is "
                                  f"unknown; choose one of {GUIDED_ROUTES}")
            if self.collector.guided_switch_after not in GUIDED_AFTER:
                raise ConfigError(f"collector.guided_switch_after={self.collector.guided_switch_after!r} is "
                                  f"unknown; choose one of {GUIDED_AFTER}")
            if self.collector.guided_switch_leave_from not in GUIDED_LEAVE_FROM:
                raise ConfigError(f"collector.guided_switch_leave_from={self.collector.guided_switch_leave_from!r} "
                                  f"is unknown; choose one of {GUIDED_LEAVE_FROM}")
            for name in ("guided_switch_leave_moves", "guided_switch_leave_frames", "guided_approach_leave_moves",
                         "guided_approach_leave_frames", "guided_stop_frames"):
                if getattr(self.collector, name) < 0:
                    raise ConfigError(f"collector.{name} must be >= 0, got {getattr(self.collector, name)}")
            if self.collector.guided_switch_max_moves < 1:
                raise ConfigError(f"collector.guided_switch_max_moves must be >= 1, got "
                                  f"{self.collector.guided_switch_max_moves}")
            if self.collector.async_collection:
                raise ConfigError("guided switches or approaches (collector.guided_switch_prob or "
                                  "guided_approach_prob > 0) need collector.async_collection=false: the "
                                  "scripted moves read the env the trainer collects with, which a worker "
                                  "process's copy is not")
            if self.method != "ours":
                raise ConfigError(f"guided switches and approaches (collector.guided_switch_prob or "
                                  f"guided_approach_prob > 0) read the agent's belief; method={self.method!r} "
                                  "has no belief (use method=ours)")
        elif self.collector.guided_stop_frames:
            raise ConfigError(f"collector.guided_stop_frames={self.collector.guided_stop_frames} stops the guides, "
                              "but none is on (collector.guided_switch_prob and guided_approach_prob are 0): set "
                              "collector.guided_stop_frames=0, or turn a guide on")
        if self.collector.task_priority_temperature is not None:
            self._check_task_priority()
        for name, value in (("env.max_support", self.env.max_support), ("env.max_steps", self.env.max_steps)):
            if value < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}")
        largest = _largest_formula(self.env)
        if largest > self.env.max_nodes:
            raise ConfigError(
                f"env.max_nodes={self.env.max_nodes} is too small for env.task_sampler={self.env.task_sampler!r} "
                f"(env.depth={self.env.depth!r}): its largest formula (a task, or what progression makes of one) "
                f"has {largest} nodes, and every formula of the belief must fit in env.max_nodes; set "
                f"env.max_nodes={largest} or more"
            )
        from .advantage import DISCOUNT_MODES

        if self.loss.discount not in DISCOUNT_MODES:
            raise ConfigError(f"loss.discount={self.loss.discount!r}: choose one of {DISCOUNT_MODES}")
        if not 0.0 < self.loss.gamma <= 1.0:
            raise ConfigError(f"loss.gamma must be in (0, 1], got {self.loss.gamma}")
        if not 0.0 <= self.loss.lmbda <= 1.0:
            raise ConfigError(f"loss.lmbda must be in [0, 1], got {self.loss.lmbda}")
        for name in ("entropy_coeff", "query_entropy_coeff"):
            value = getattr(self.loss, name)
            if value is not None and value < 0:
                raise ConfigError(f"loss.{name} must be >= 0 (a weight on the entropy bonus), got {value}")
        if self.loss.policy_loss not in POLICY_LOSSES:
            raise ConfigError(f"loss.policy_loss={self.loss.policy_loss!r}: choose one of {POLICY_LOSSES}")
        if self.loss.kl_target <= 0 or self.loss.kl_beta < 0:
            raise ConfigError(f"loss.kl_target must be > 0 and loss.kl_beta >= 0, got {self.loss.kl_target} and "
                              f"{self.loss.kl_beta}")
        if self.loss.uncertainty_weight < 0:
            raise ConfigError(f"loss.uncertainty_weight must be >= 0 (0: unweighted), got "
                              f"{self.loss.uncertainty_weight}")
        if self.loss.guide_imitation_coeff < 0:
            raise ConfigError(f"loss.guide_imitation_coeff must be >= 0 (0: off), got "
                              f"{self.loss.guide_imitation_coeff}")
        if self.loss.guide_imitation_coeff > 0 and not (self.collector.guided_switch_prob > 0
                                                        or self.collector.guided_approach_prob > 0):
            raise ConfigError("loss.guide_imitation_coeff > 0 imitates the guides' moves, and this run has none: set "
                              "collector.guided_switch_prob > 0 (or collector.guided_approach_prob > 0), or "
                              "loss.guide_imitation_coeff=0")
        if self.optim.name not in OPTIMIZERS:
            raise ConfigError(f"optim.name={self.optim.name!r}: choose one of {OPTIMIZERS}")
        if not 0.0 <= self.optim.momentum < 1.0 or (self.optim.momentum and self.optim.name != "sgd"):
            raise ConfigError(f"optim.momentum={self.optim.momentum} must be in [0, 1) and is for optim.name=sgd only")
        if self.optim.uncertain_head_lr is not None and self.model.uncertain_head is None:
            raise ConfigError("optim.uncertain_head_lr is the learning rate of model.uncertain_head's second heads: "
                              "set model.uncertain_head too, or leave it null")
        for name in ("lr", "query_lr", "uncertain_head_lr"):
            value = getattr(self.optim, name)
            if value is not None and value < 0:
                raise ConfigError(f"optim.{name} must be >= 0 (the optimizer's step size; 0 holds the actor fixed), "
                                  f"got {value}")
        self._check_lr_schedule()
        from ..methods import method_spec

        if (self.loss.query_normalize_advantage is not None or self.loss.query_entropy_coeff is not None) and \
                not method_spec(self.method).query_policy:
            raise ConfigError(f"loss.query_normalize_advantage / loss.query_entropy_coeff set the query policy's "
                              f"PPO, and method={self.method!r} has no query policy; leave them null")
        if self.optim.query_lr is not None and not method_spec(self.method).query_policy:
            raise ConfigError(f"optim.query_lr sets the query policy's learning rate, and method={self.method!r} "
                              "has no query policy; leave it null")
        if self.logger.backend not in ("csv", "tensorboard", "none"):
            raise ConfigError(f"logger.backend={self.logger.backend!r}: choose csv, tensorboard or none")
        return self

    def _check_lr_schedule(self) -> None:
        """``optim.lr_schedule`` and its settings (training.lr_schedule)."""
        from .lr_schedule import LR_SCHEDULES

        o = self.optim
        if o.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"optim.lr_schedule={o.lr_schedule!r}: choose one of {LR_SCHEDULES}")
        if o.lr_schedule == "constant":
            return
        if o.lr_anneal_frames is None or o.lr_anneal_frames <= 0:
            raise ConfigError(f"optim.lr_schedule={o.lr_schedule} needs optim.lr_anneal_frames > 0 (the frames over "
                              f"which the lr falls), got {o.lr_anneal_frames}; e.g. optim.lr_anneal_frames=1000000")
        if o.lr_anneal_start < 0:
            raise ConfigError(f"optim.lr_anneal_start must be >= 0 frames, got {o.lr_anneal_start}")
        if not 0.0 <= o.lr_final_factor <= 1.0:
            raise ConfigError(f"optim.lr_final_factor must be in [0, 1] (the lr's final share of its own value), got "
                              f"{o.lr_final_factor}")

    def _check_task_priority(self) -> None:
        """``collector.task_priority_*`` (training.task_priority): values in range, the trainer's own env, a
        sampler of fixed tasks."""
        c = self.collector
        if not c.task_priority_temperature > 0:
            raise ConfigError(f"collector.task_priority_temperature={c.task_priority_temperature}: the weights' "
                              "temperature must be > 0 (e.g. 0.3; larger is closer to uniform), or null for uniform "
                              "task draws")
        if not 0.0 <= c.task_priority_uniform <= 1.0:
            raise ConfigError(f"collector.task_priority_uniform={c.task_priority_uniform}: the share of episodes "
                              "drawn uniformly must be in [0, 1]")
        if c.task_priority_window < 1:
            raise ConfigError(f"collector.task_priority_window={c.task_priority_window}: the decay's window in "
                              "updates must be >= 1")
        if not c.task_priority_prior_episodes >= 0:
            raise ConfigError(f"collector.task_priority_prior_episodes={c.task_priority_prior_episodes} must be >= 0 "
                              "(pseudo-episodes; 0: no shrinking)")
        if c.task_priority_start < 0:
            raise ConfigError(f"collector.task_priority_start={c.task_priority_start} must be >= 0 (frames)")
        if c.async_collection:
            raise ConfigError("collector.task_priority_temperature needs collector.async_collection=false: the "
                              "trainer sets the task weights on the env it collects with, which a worker "
                              "process's copy is not")
        sampler = task_sampler_of(self.env)
        tasks = getattr(sampler, "tasks", ())
        if not hasattr(sampler, "set_weights") or len(tasks) < 2:
            raise ConfigError(f"collector.task_priority_temperature weighs a fixed set of tasks; "
                              f"env.task_sampler={self.env.task_sampler!r} has "
                              f"{'an open space' if not tasks else f'{len(tasks)} task'}: use grid_subset_<n> "
                              "(n >= 2), fig4 or section_va, or set collector.task_priority_temperature=null")


def check_device(device: str, *, present: bool = True) -> torch.device:
    """``device`` (the ``device`` key) as a ``torch.device``; a :class:`ConfigError` naming the fix when it is not a
    CPU or CUDA device, or (``present``) not one this machine has. :meth:`TrainConfig.validate` checks the name
    only (a checkpoint trained on a GPU is evaluated or resumed on a CPU machine); training checks the machine,
    before it touches the run folder."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"device={device!r} is not a torch device: use cpu, cuda or cuda:N") from None
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"device={device!r}: the update runs on cpu or cuda (cuda:N), not on {dev.type}")
    if dev.type == "cpu" or not present:
        return dev
    if not torch.cuda.is_available():
        raise ConfigError(f"device={device!r}, but this torch sees no CUDA device (torch.cuda.is_available() is "
                          f"False, torch {torch.__version__}): train with device=cpu (the default), or on a machine "
                          "with an NVIDIA GPU and a CUDA build of torch")
    if dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ConfigError(f"device={device!r}: this machine has {torch.cuda.device_count()} CUDA device(s), "
                          f"numbered from 0: use cuda:0 .. cuda:{torch.cuda.device_count() - 1}")
    return dev


def _largest_formula(env: EnvConfig) -> int:
    """``max_formula_size()`` of the task sampler the env of ``env`` gets (0 if the sampler cannot tell)."""
    size_of = getattr(task_sampler_of(env), "max_formula_size", None)
    return size_of() if callable(size_of) else 0


def task_sampler_of(env: EnvConfig):
    """The task sampler the env of ``env`` gets; one that cannot be built is a :class:`ConfigError` naming
    ``env.task_sampler`` and ``env.depth``."""
    from ..envs.factory import resolve_sampler
    from ..ltl.samplers import GridTaskSampler

    try:
        if env.name == "pipe":
            from ..envs.pipe import PipeLTLEnv
            from ..envs.pipe_factory import pipe_task_sampler

            props, default = PipeLTLEnv.propositions, pipe_task_sampler(env.depth)
        else:
            from ..envs.grid import GridLTLEnv

            props = GridLTLEnv.propositions
            default = GridTaskSampler(depth=env.depth, others=props[2:])
        sampler = resolve_sampler(env.task_sampler, default, props, env.depth)
    except ValueError as e:
        raise ConfigError(f"env.task_sampler={env.task_sampler!r} with env.depth={env.depth!r}: {e}") from None
    return sampler


def _build(cls, data: dict[str, Any], path: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'} must be a mapping, got {data!r}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        where = f" in group '{path}'" if path else ""
        raise ConfigError(f"unknown config key(s) {unknown}{where}; known keys: {sorted(known)}")
    kwargs = {}
    for name, value in data.items():
        default = getattr(cls(), name)
        if is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{path}.{name}" if path else name)
        elif default is None:  # an optional setting ("float | None"): null, or a value of the annotated type
            typ = {"float": float, "int": int, "str": str, "bool": bool}[str(known[name].type).split("|")[0].strip()]
            kwargs[name] = None if value is None else _coerce(value, typ, f"{path}.{name}" if path else name)
        else:
            kwargs[name] = _coerce(value, type(default), f"{path}.{name}" if path else name)
    return cls(**kwargs)


def _coerce(value, typ, path):
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{path} must be true/false, got {value!r}")
    if typ is str:
        return str(value)
    if isinstance(value, bool):
        raise ConfigError(f"{path} must be a {typ.__name__}, got the boolean {value!r}")
    try:
        out = typ(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{path} must be a {typ.__name__}, got {value!r}") from None
    if typ is int and isinstance(value, float) and value != int(value):
        raise ConfigError(f"{path} must be an integer, got {value!r}")
    return out


def from_dict(data: dict[str, Any]) -> TrainConfig:
    """Build and validate a :class:`TrainConfig`; unknown keys and ill-typed values raise :class:`ConfigError`."""
    return _build(TrainConfig, dict(data), "").validate()


def to_dict(cfg: TrainConfig) -> dict[str, Any]:
    return asdict(cfg)


def compose_recipe(recipes_dir: str | Path, config_name: str, overrides: list[str],
                   job_name: str = "laqbl_rl") -> dict[str, Any]:
    """The training config of ``<recipes_dir>/<config_name>.yaml`` composed by Hydra with ``overrides`` (as
    ``recipes/train_grid.py`` gets it from the command line), resolved to a plain dict without Hydra's own
    ``hydra`` key: what :func:`from_dict` takes. Hydra's and OmegaConf's errors (an unknown key, a bad
    override) propagate unchanged, for the caller to report."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(Path(recipes_dir).resolve()), version_base="1.3", job_name=job_name):
        data = OmegaConf.to_container(compose(config_name=config_name, overrides=list(overrides)), resolve=True)
    data.pop("hydra", None)
    return data
