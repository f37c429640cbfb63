"""``python -m laqbl_rl.inspect --checkpoint CKPT``: the inspection page for a pipe checkpoint (package docstring)."""

from __future__ import annotations

import argparse
import ipaddress
import sys

from ..env_options import RENDER_MODES

__all__ = ["build_parser", "main", "make_session"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m laqbl_rl.inspect",
                                description="A local web page where a human operator is the pipe scene's event "
                                            "detector, for a checkpoint's learned action and query policies.")
    p.add_argument("--checkpoint", required=True, help="a pipe training checkpoint (runs/pipe_*/checkpoint.pt)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--answer-timeout", type=float, default=300.0,
                   help="seconds a query waits for the operator before the episode ends (0 < S; default 300)")
    p.add_argument("--episodes", type=int, default=None, help="how many episodes (default: until stopped)")
    p.add_argument("--seed", type=int, default=10_000, help="episode seed (tasks, gauge readings)")
    p.add_argument("--max-steps", type=int, default=None, help="episode length (default: the checkpoint's)")
    p.add_argument("--render", default="cache", choices=list(RENDER_MODES),
                   help="cache (default: the 48 images rendered once, identical to live) or live")
    p.add_argument("--step-delay", type=float, default=0.2, help="seconds between steps, to follow the arm")
    p.add_argument("--log", default="runs/inspect/episodes.jsonl", help="episode log (JSON lines, appended)")
    return p


def _check(args) -> str | None:
    if args.answer_timeout <= 0:
        return f"--answer-timeout must be > 0 seconds, got {args.answer_timeout}"
    if not 0 < args.port < 65536:
        return f"--port must be in 1..65535, got {args.port}"
    if args.episodes is not None and args.episodes < 1:
        return f"--episodes must be >= 1, got {args.episodes}"
    if args.step_delay < 0:
        return f"--step-delay must be >= 0, got {args.step_delay}"
    if args.max_steps is not None and args.max_steps < 1:
        return f"--max-steps must be >= 1, got {args.max_steps}"
    return None


def make_session(args):
    """The :class:`~laqbl_rl.inspect.session.InspectionSession` of parsed ``args`` (loads the checkpoint)."""
    from .build import load_inspection
    from .session import InspectionSession

    env, policy, info = load_inspection(args.checkpoint, args.seed, max_steps=args.max_steps, render=args.render)
    session = InspectionSession(env, policy, answer_timeout=args.answer_timeout, step_delay=args.step_delay,
                                max_episodes=args.episodes, log_path=args.log)
    return session, info


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    problem = _check(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    import torch

    from ..training.checkpoint import CheckpointError

    torch.set_num_threads(1)
    try:
        session, info = make_session(args)
    except (CheckpointError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    import uvicorn

    from .server import create_app

    if not _loopback(args.host):
        print(f"warning: binding {args.host}: anyone who reaches this address can answer the robot's queries",
              file=sys.stderr)
    print(f"[inspect] {info['method']} checkpoint {args.checkpoint} ({info['frames']} frames); open "
          f"http://{args.host}:{args.port}/ ; episodes logged to {args.log}", flush=True)
    uvicorn.run(create_app(session), host=args.host, port=args.port, log_level="warning")
    return 0


if __name__ == "__main__":
    sys.exit(main())
