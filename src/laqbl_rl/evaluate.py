"""Evaluate a policy with the paper's metrics (Section V.B.3, Table I; :mod:`laqbl_rl.metrics`).

    python -m laqbl_rl.evaluate --env grid --policy scripted:reactive --episodes 1000 --seed 1 --json
    python -m laqbl_rl.evaluate --checkpoint runs/ours/checkpoint.pt --episodes 1000 --depth 5 --json

The env settings (``--depth``, ``--task-sampler``, ``--detector``, ``--p-expert``, ``--p-high``, ``--p-low``,
``--query-failure-prob``, ``--bonus``, ``--max-steps``, ``--render``) default to the checkpoint's training
config (for ``--policy``: to the env's defaults, the paper's setting); each flag overrides its setting. The
output lists the settings used, where they came from (``settings_from``) and which flags set them
(``overrides``). The training-time aids are off whatever the run trained with: every episode starts at the
centre (not ``env.random_start`` or ``env.near_uncertain_start``) and pays ``env.bonus`` (not the bonus
schedule's ``env.bonus_start``).

Episodes are split evenly over ``--num-envs`` parallel envs (each runs its quota, so short episodes are
not over-represented). ``--seed`` seeds the episodes (tasks, maps of ``--policy``, detector draws) and the
policy's action draws, so one command gives the same figures run to run. Prints a table, or one JSON
object with ``--json``.

A checkpoint's policies sample their actions, as the paper's stochastic policies do; ``--actions mode``
takes each distribution's most likely value instead (the move with the largest probability, a query where
pi^q(1) > 1/2), a diagnostic of how much of a metric is the sampling's noise. The output's ``actions`` says
which.

``--video PATH`` (``.gif``, or ``.mp4`` with imageio's ffmpeg plugin) records ``--video-episodes`` episodes
of one env instead of the evaluation: the map (or the pipe's camera), the agent, its trail, the belief's
branches and the queries (:mod:`laqbl_rl.render.video`); it prints those episodes' outcomes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import torch

from . import keys
from .env_options import RENDER_MODES, EnvOptions, PipeOptions
from .methods import MOVE_PHASE
from .metrics import EpisodeMetrics
from .policies.scripted import SCRIPTED_POLICIES, ScriptedPolicy
from .training.checkpoint import EVAL_ACTIONS
from .training.config import LossConfig

__all__ = ["evaluate", "main", "make_env"]

_DEFAULT_LOSS = LossConfig()


def make_env(env: str, num_envs: int, method: str, seed: int, **options):
    if env == "grid":
        from .envs import make_grid_env

        return make_grid_env(num_envs, method, seed, **options)
    if env == "pipe":
        from .envs import make_pipe_env

        return make_pipe_env(num_envs, method, seed, **options)
    raise ValueError(f"unknown env {env!r}; choose 'grid' or 'pipe'")


@torch.no_grad()
def evaluate(env, policy, episodes: int, max_env_steps: int | None = None, gamma: float | None = None,
             discount: str = "per_decision", seed: int | None = None) -> dict:
    """Run ``policy`` (callable td -> td) on the batched ``env`` until every env finished its quota.

    With ``gamma``, the summary has ``discounted_return_mean`` on the clock of ``discount`` (the action
    policy's decisions are the steps with ``phase`` 0, or every step in a stack without phases).
    With ``seed``, the policy's random draws (torch's global generator: a sampling policy's actions,
    ``env.rand_action``) start from ``torch.manual_seed(seed)`` inside ``torch.random.fork_rng()``, so the
    same call on an env built with the same seed gives the same summary, and the caller's generator state
    is left as it was. The env's own draws (detector, query failure, tasks) follow its own seed."""
    if seed is None:
        return _evaluate(env, policy, episodes, max_env_steps, gamma, discount)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        return _evaluate(env, policy, episodes, max_env_steps, gamma, discount)


def _evaluate(env, policy, episodes, max_env_steps, gamma, discount) -> dict:
    b = env.batch_size[0]
    quota = math.ceil(episodes / b)
    metrics = EpisodeMetrics(b, quota, gamma=gamma, discount=discount)
    td = env.reset()
    limit = max_env_steps or quota * 10 * 1000
    for _ in range(limit):
        td = policy(td)
        phase = td.get(keys.PHASE, None)
        decision = None if phase is None else phase == MOVE_PHASE
        out, td = env.step_and_maybe_reset(td)
        metrics.update(out.get("next"), decision)
        if metrics.complete:
            break
    else:
        raise RuntimeError(f"evaluation did not finish {episodes} episodes in {limit} steps")
    # keep exactly `episodes`: the first ones of each env's quota, interleaved
    summary = _trim(metrics, episodes).summary()
    return summary


def _trim(metrics: EpisodeMetrics, episodes: int) -> EpisodeMetrics:
    n = len(metrics)
    if n <= episodes:
        return metrics
    out = EpisodeMetrics(metrics.num_envs, gamma=metrics.gamma, discount=metrics.discount)
    out.episodes = {k: v[:episodes] for k, v in metrics.episodes.items()}
    return out


def _format(summary: dict) -> str:
    width = max(len(k) for k in summary)
    lines = []
    for k, v in summary.items():
        lines.append(f"{k:<{width}}  {v:.4f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    return "\n".join(lines)


def _env_defaults(env: str) -> dict:
    """The env defaults (:class:`~laqbl_rl.env_options.EnvOptions`, the paper's setting) of the settings
    an evaluation reports (those of a checkpoint's eval)."""
    from .training.checkpoint import EVAL_SETTINGS

    defaults = PipeOptions() if env == "pipe" else EnvOptions()
    names = EVAL_SETTINGS + (("render",) if env == "pipe" else ())
    return {k: getattr(defaults, k) for k in names}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m laqbl_rl.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--env", default=None, choices=["grid", "pipe"], help="default: grid, or the checkpoint's")
    p.add_argument("--policy", default=None, help=f"scripted:{{{','.join(SCRIPTED_POLICIES)}}} or random")
    p.add_argument("--checkpoint", default=None, help="a training checkpoint (evaluates its learned policies)")
    p.add_argument("--method", default=None, help="env stack (default: ours, or the checkpoint's method)")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--num-envs", type=int, default=50)
    p.add_argument("--seed", type=int, default=10_000,
                   help="episode seed, also of the policy's action draws (keep it distinct from training seeds)")
    p.add_argument("--map-seed", type=int, default=None, help="map of this training seed (default: --seed)")
    # env settings: None = the checkpoint's training config, else the env's default (the paper's setting)
    p.add_argument("--depth", default=None, help="task depth: 2-4 (training distribution) or 5 (OOD)")
    p.add_argument("--task-sampler", default=None,
                   help="tasks (ltl.samplers.make_sampler): grid (the space), fig5, grid_subset_<n>, "
                        "grid_subset_<n>@<k> (the k-th of those n alone), ...")
    p.add_argument("--detector", default=None,
                   help="event detector: expert_beginner | accuracy | perfect | cnn (pipe, --detector-checkpoint)")
    p.add_argument("--detector-checkpoint", default=None, help="--detector cnn: the learned detector's weights")
    p.add_argument("--p-expert", type=float, default=None)
    p.add_argument("--p-high", type=float, default=None)
    p.add_argument("--p-low", type=float, default=None)
    p.add_argument("--query-failure-prob", type=float, default=None)
    p.add_argument("--bonus", type=float, default=None)
    p.add_argument("--max-steps", type=int, default=None, help="episode length in env steps")
    p.add_argument("--light-query-veto", type=float, default=None, metavar="W",
                   help="beyond the paper, a diagnostic: void certain readings that would complete only a belief "
                        "branch below W (0: off; default: the checkpoint's, else off)")
    p.add_argument("--render", default=None, choices=list(RENDER_MODES),
                   help="pipe env: render every step (live, the default) or look up the pre-rendered images")
    p.add_argument("--num-workers", type=int, default=None, help="pipe env, render=live: render processes")
    p.add_argument("--gamma", type=float, default=_DEFAULT_LOSS.gamma,
                   help="discount of discounted_return_mean (default: the training default)")
    p.add_argument("--discount", default=_DEFAULT_LOSS.discount, choices=["per_decision", "per_step"],
                   help="clock of the discount: per decision of the action policy (the training default) "
                        "or per env step")
    p.add_argument("--actions", default=None, choices=list(EVAL_ACTIONS),
                   help="--checkpoint: sample the learned policies' actions (the paper's; default) or take their "
                        "modes (a diagnostic: the most likely move, a query where pi^q(1) > 1/2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--video", default=None, metavar="PATH",
                   help="write --video-episodes episodes (one env) as a .gif or .mp4 instead of evaluating")
    p.add_argument("--video-episodes", type=int, default=1, help="episodes in the --video (default 1)")
    p.add_argument("--video-fps", type=float, default=4.0, help="frames (env steps) per second of the --video")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if (args.policy is None) == (args.checkpoint is None):
        print("error: give exactly one of --policy or --checkpoint", file=sys.stderr)
        return 2
    if args.episodes < 1 or args.num_envs < 1:
        print("error: --episodes and --num-envs must be >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    # the settings given on the command line; the others are the checkpoint's, else the env's defaults
    options = {k: v for k, v in dict(depth=args.depth, task_sampler=args.task_sampler, detector=args.detector,
                                     p_expert=args.p_expert, p_high=args.p_high, p_low=args.p_low,
                                     query_failure_prob=args.query_failure_prob,
                                     bonus=args.bonus, max_steps=args.max_steps, map_seed=args.map_seed,
                                     render=args.render, num_workers=args.num_workers,
                                     detector_checkpoint=args.detector_checkpoint,
                                     light_query_veto=args.light_query_veto).items() if v is not None}
    if not 0.0 <= options.get("light_query_veto", 0.0) <= 1.0:
        print("error: --light-query-veto is a belief weight in [0, 1] (0: off)", file=sys.stderr)
        return 2
    if args.checkpoint is None and (args.env or "grid") != "pipe" and ("render" in options or "num_workers" in options):
        print("error: --render and --num-workers apply to --env pipe only", file=sys.stderr)
        return 2
    if args.actions is not None and args.checkpoint is None:
        print("error: --actions applies to --checkpoint only (a scripted or random policy has no distributions)",
              file=sys.stderr)
        return 2
    num_envs = min(args.num_envs, args.episodes)
    if args.video is not None:  # the path and the writer are checked before any env is built
        from .render import check_video_path

        try:
            check_video_path(args.video)
            if args.video_episodes < 1 or args.video_fps <= 0:
                raise ValueError("--video-episodes must be >= 1 and --video-fps > 0")
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        num_envs = 1
    try:
        if args.checkpoint is not None:
            from .training.checkpoint import load_policy_for_eval

            env, policy, info = load_policy_for_eval(args.checkpoint, args.env, num_envs, args.seed, args.method,
                                                     actions=args.actions or "sample", **options)
            name = f"checkpoint:{args.checkpoint}"
            env_name, method, used = info["env"], info["method"], {**info["settings"], "settings_from": "checkpoint"}
            used["overrides"] = info["overrides"]
            used["checkpoint_frames"] = info["frames"]  # how long the evaluated policy was trained
            used["actions"] = info["actions"]
        else:
            env_name, method = args.env or "grid", args.method or "ours"
            env = make_env(env_name, num_envs, method, args.seed, **options)
            used = {**_env_defaults(env_name), "map_seed": args.seed, **options, "settings_from": "env defaults"}
            used.pop("num_workers", None)
            used["overrides"] = sorted(k for k in options if k != "num_workers")
            kind, _, behaviour = args.policy.partition(":")
            if kind == "scripted":
                policy = ScriptedPolicy(env, behaviour)
            elif kind == "random":
                policy = lambda td: env.rand_action(td)
            else:
                raise ValueError(f"unknown policy {args.policy!r}; use scripted:<name> or random")
            name = args.policy
        if args.video is not None:
            from .render import record_video

            title = f"{method}: {os.path.basename(args.checkpoint) if args.checkpoint else args.policy}"
            summary = record_video(env, policy, args.video, args.video_episodes, args.video_fps, title=title,
                                   seed=args.seed)
        else:
            summary = evaluate(env, policy, args.episodes, gamma=args.gamma, discount=args.discount, seed=args.seed)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    summary = {"policy": name, "env": env_name, "method": method, "seed": args.seed, **used, "gamma": args.gamma,
               "discount": args.discount, **summary}
    print(json.dumps(summary) if args.json else _format(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
