"""The env settings and their defaults, in one place: :class:`EnvOptions` (both envs) and
:class:`PipeOptions` (plus the pipe's rendering).

The defaults are the paper's setting (Section V.B: depth 2..4, the Expert/Beginner detector with
p_expert 0.5, p_high 0.95, p_low 0.5, query failure 0.1, r~ 0.4, 200-step episodes; K = 8, N = 64).
Who reads them: the env factories (``make_grid_env(**options)`` / ``make_pipe_env(**options)`` build an
:class:`EnvOptions` / :class:`PipeOptions` from their keyword arguments), the training config
(``training.config.EnvConfig`` subclasses :class:`PipeOptions`, so ``env.p_expert=...`` overrides keep
their keys), the trainer's ``make_env_for`` and ``python -m laqbl_rl.evaluate`` (which reports these
defaults for a scripted policy). ``recipes/config_grid.yaml`` and ``config_pipe.yaml`` repeat them for
Hydra; a test checks that they agree.

The transforms keep constructor defaults of their own, as building blocks (``QueryTurns`` and
``QueryAsAction``: no query failure); the factories always pass these options.

Pure Python: imports nothing from the rest of the package but :mod:`laqbl_rl.belief`'s K default.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .belief import DEFAULT_MAX_SUPPORT

__all__ = ["EnvOptions", "PipeOptions", "RENDER_MODES", "env_options"]

RENDER_MODES = ("live", "cache")  #: the pipe env's rendering: every step, or the 48 images looked up


@dataclass
class EnvOptions:
    """The settings of a method's env stack, shared by the grid and pipe envs (defaults: the paper's)."""

    max_steps: int = 200  #: episode length in env steps (paper: 200; move and query steps count)
    depth: str = "2-4"  #: task depth range of the task space ("2-4" training, "5" out of distribution)
    #: grid (the env's own task space) | fig5 (its one Fig. 5 task) | grid_subset_<n> (n fixed tasks of
    #: the space) | grid_subset_<n>@<k> (the k-th of them alone) | section_va | Until_a_b_c_d |
    #: Eventually_a_b_c_d (ltl.samplers.make_sampler); the factories also take a TaskSampler
    task_sampler: str = "grid"
    #: expert_beginner | accuracy | perfect (transforms.EventDetector) | cnn (pipe only: the learned camera
    #: detector of detector_checkpoint, transforms.CNNDetector)
    detector: str = "expert_beginner"
    #: probability that an episode's detector is the Expert (Fig. 3(b), Table I); detector=cnn: that its
    #: camera conditions are good (else poor)
    p_expert: float = 0.5
    #: detector=cnn: the learned detector's weights (scripts/train_cnn_detector.py; committed:
    #: docs/checkpoints/cnn_detector.pt); read only with detector=cnn (so by the pipe alone)
    detector_checkpoint: str = ""
    p_high: float = 0.95  #: the Expert's accuracy on the uncertain cell
    p_low: float = 0.5  #: the Beginner's
    query_failure_prob: float = 0.1  #: a query on an empty cell ends the episode with this probability
    bonus: float = 0.4  #: r~, paid when the truth completes the uncertain disjunct
    #: the bonus schedule (beyond the paper, which keeps r~ fixed: README "The bonus schedule"): r~ of the
    #: episodes of training starts at bonus_start and goes linearly to bonus over bonus_anneal_frames frames
    #: (belief.annealed_bonus); None: bonus throughout. Evaluation pays bonus.
    bonus_start: float | None = None
    bonus_anneal_frames: int = 0
    max_support: int = DEFAULT_MAX_SUPPORT  #: K, the belief's support cap
    max_nodes: int = 64  #: N, the node cap of a formula graph
    new_map_each_episode: bool = False  #: grid: a new map at every reset (the pipe layout is fixed)
    #: grid: start each episode on a uniformly drawn empty cell instead of the centre (exploring starts, beyond
    #: the paper: README "Ladder, rung 1, over seeds and maps"); a checkpoint's evaluation starts at the centre
    random_start: bool = False
    #: grid: the probability that an episode starts on an empty cell beside an uncertain ("ab") cell, drawn
    #: uniformly among them (beyond the paper, a training aid: the reading and the choice after it come within
    #: a move; README "Starts beside the ab cell"); else the centre (or random_start's cell). A checkpoint's
    #: evaluation starts at the centre
    near_uncertain_start: float = 0.0
    #: grid: the observation centred on the agent (the map rolled on the torus so that the agent's cell is
    #: the centre pixel), LTL2Action's view in its LetterWorld experiments (Letter-7x7-v3); False: the fixed
    #: map view. Part of the policy's input, so an evaluation keeps the checkpoint's (a checkpoint without
    #: the key was trained with the fixed view: keep this default False or map old configs explicitly)
    agent_centric: bool = False
    #: beyond the paper, a diagnostic scaffold (docs/reactivity_log.md, "The loss is in one query"): a certain
    #: reading (one proposition at O = 1) that would make a belief branch of weight below this value true while
    #: the heaviest branch stays open is void: neither the belief nor the truth progresses, as if the detector
    #: had not been queried (the query still counts). 0: off, the paper's semantics (any completed branch ends
    #: the episode). Part of the env: an evaluation keeps the checkpoint's value unless told otherwise
    light_query_veto: float = 0.0


@dataclass
class PipeOptions(EnvOptions):
    """:class:`EnvOptions` plus the pipe env's rendering (:class:`~laqbl_rl.envs.pipe.PipeLTLEnv`)."""

    render: str = "live"  #: live (render every step) | cache (48 images rendered once; exact)
    num_workers: int = 0  #: render processes for render=live (0: in the env's process)


def env_options(cls: type[EnvOptions], options: dict, where: str) -> EnvOptions:
    """``cls(**options)`` with ``None`` values left at their defaults; an unknown key raises ``TypeError``
    naming ``where`` and the known keys."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"{where} got unknown option(s) {unknown}; known options: {sorted(known)}")
    return cls(**{k: v for k, v in options.items() if v is not None})
