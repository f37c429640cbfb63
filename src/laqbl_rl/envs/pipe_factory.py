"""``make_pipe_env``: the piping-inspection env (:class:`~laqbl_rl.envs.pipe.PipeLTLEnv`) with a method's
full transform stack (the same stacks as the grid: :func:`~laqbl_rl.envs.factory.stack_transforms`)."""

from __future__ import annotations

from torchrl.envs import TransformedEnv

from ..env_options import PipeOptions, env_options
from ..ltl.samplers import GridTaskSampler
from ..methods import method_spec
from .factory import resolve_sampler, stack_transforms
from .pipe import EVENTS, IMAGE_HEIGHT, IMAGE_WIDTH, PipeLTLEnv

__all__ = ["cnn_detector", "make_pipe_env", "pipe_task_sampler"]


def pipe_task_sampler(depth="2-4") -> GridTaskSampler:
    """The paper's task space with the gauge's reading as the uncertain disjunction (Section VI.C: "the
    proposition assigned to whether the meter value is normal or abnormal is set to the uncertain
    disjunction"): ``(F(normal & S_n) | F(abnormal & S_a)) | S_c`` over the 10 event propositions."""
    return GridTaskSampler(depth=depth, uncertain=("normal", "abnormal"), others=EVENTS)


def make_pipe_env(num_envs: int = 1, method: str = "ours", seed: int = 0, *, map_seed: int | None = None,
                  frames_done: int = 0, **options) -> TransformedEnv:
    """The pipe-inspection env with the full stack of ``method`` (defaults: the paper's setting).

    Args:
        num_envs: B, the batch of envs stepped together.
        method: one of :data:`~laqbl_rl.methods.METHODS`.
        seed: seeds the base env (gauge readings) and each transform.
        map_seed: accepted for the grid's interface; the layout is fixed, so it changes nothing.
        frames_done: training frames already done (a resumed run's): where the bonus schedule starts.
        options: the fields of :class:`~laqbl_rl.env_options.PipeOptions`: those of
            :func:`~laqbl_rl.envs.factory.make_grid_env` (``task_sampler`` ``"grid"`` or ``None``: the pipe's
            own task space, :func:`pipe_task_sampler`; ``new_map_each_episode`` only ``False``: the pipe
            layout is fixed), and ``render`` (``"live"``: render the scene at every step, or ``"cache"``:
            the 48 distinct images rendered once, then looked up; exact) and ``num_workers`` (render
            processes; 0: render in this process): :class:`~laqbl_rl.envs.pipe.PipeLTLEnv`.
            ``detector="cnn"``: the learned camera detector of ``detector_checkpoint``
            (:func:`cnn_detector`), loaded before anything renders.
    """
    spec = method_spec(method)
    opts = env_options(PipeOptions, options, "make_pipe_env")
    if opts.new_map_each_episode:
        raise ValueError("new_map_each_episode=True: the pipe env's layout is fixed (paper Section VI.C)")
    if opts.random_start:
        raise ValueError("random_start=True is a grid option: the pipe env starts at its fixed start cell")
    if opts.agent_centric:
        raise ValueError("agent_centric=True is a grid option: the pipe's observation is its hand camera's image")
    if opts.near_uncertain_start:
        raise ValueError("near_uncertain_start > 0 is a grid option: the pipe env starts at its fixed start cell")
    props = PipeLTLEnv.propositions
    sampler = resolve_sampler(opts.task_sampler, pipe_task_sampler(opts.depth), props, opts.depth)
    detector = cnn_detector(opts.detector_checkpoint, opts.p_expert, seed) if opts.detector == "cnn" else None
    base = PipeLTLEnv(num_envs=num_envs, seed=seed, max_steps=opts.max_steps, render=opts.render,
                      num_workers=opts.num_workers, map_seed=map_seed)
    return stack_transforms(base, spec, seed, opts, task_sampler=sampler, detector=detector,
                            frames_done=frames_done)


def cnn_detector(checkpoint: str, p_good: float, seed: int):
    """The :class:`~laqbl_rl.transforms.cnn_detector.CNNDetector` of a detector checkpoint
    (:mod:`laqbl_rl.detectors.checkpoint`) for the pipe env: good camera conditions with probability
    ``p_good``, the checkpoint's capture perturbations. A missing or malformed checkpoint, or one for other
    classes or images, raises ``FileNotFoundError`` / ``ValueError`` naming the fix."""
    from ..detectors.checkpoint import TRAIN_HINT, load_detector
    from ..transforms.cnn_detector import CNNDetector

    if not checkpoint:
        raise ValueError(f"detector='cnn' needs detector_checkpoint=PATH (env.detector_checkpoint=PATH): {TRAIN_HINT}")
    loaded = load_detector(checkpoint)
    group = PipeLTLEnv.uncertain_groups[0]
    if loaded.classes != tuple(group) or loaded.image_shape != (3, IMAGE_HEIGHT, IMAGE_WIDTH):
        raise ValueError(f"detector checkpoint {checkpoint!r} classifies {loaded.classes} on images "
                         f"{loaded.image_shape}; the pipe env needs {tuple(group)} on (3, {IMAGE_HEIGHT}, "
                         f"{IMAGE_WIDTH}): {TRAIN_HINT}")
    return CNNDetector(PipeLTLEnv.propositions, PipeLTLEnv.uncertain_groups, loaded.model, capture=loaded.capture,
                       poor_capture=loaded.poor_capture, p_good=p_good, seed=seed * 7919 + 1)
