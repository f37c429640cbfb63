"""``InspectionSession``: runs pipe episodes with a policy in a thread and is the operator of the stack's
:class:`~laqbl_rl.transforms.human_detector.HumanDetector`: when the query reaches the gauge it publishes the
query (hand-camera image, step) and waits for the answer given through :meth:`InspectionSession.answer`.

**Episodes.** The first starts with :meth:`start`; each next one when the operator asks (:meth:`next_episode`),
up to ``max_episodes``. Each step the session snapshots what the page shows (:meth:`state`): the task, the
belief (formula text and weight of each branch, merged by formula, heaviest first), the step, the return and
how the episode ended. A finished episode is appended as one JSON line to ``log_path`` (and kept in
:attr:`episodes`): task, steps, return, how it ended, every answer given, the final belief, the gauge's true
reading.

**Waiting.** A query waits up to ``answer_timeout`` seconds (``None``: for ever). Without an answer the episode
ends cleanly: the detector writes O = null, the episode is truncated there, and it is logged with ``ended_by =
"operator timeout"`` and everything it did until then. Closing the session ends a waiting episode the same way
(``"stopped"``).

**Control.** One operator controls the session at a time: :meth:`connect` hands the first caller a token; a
second caller gets :class:`SessionError` 409 while the holder is in contact (any call with its token) within
``control_idle_s`` seconds; :meth:`disconnect` releases it. Answers and "next episode" need the token.

**Bad input** raises :class:`SessionError` (HTTP status, message) and changes nothing: a missing token (401),
another operator's token (403), an unknown option (422), an answer when no query is pending or for another
query than the pending one (409).
"""

from __future__ import annotations

import io
import json
import secrets
import threading
import time
import traceback
from pathlib import Path

import torch
from torchrl.envs.utils import step_mdp

from .. import keys
from ..transforms import BeliefProgression
from ..transforms.human_detector import OPERATOR_TIMED_OUT, HumanDetector, QueryRequest
from .options import ANSWER_OPTIONS, OPTION_IDS, option_output

__all__ = ["InspectionSession", "SessionError", "png_bytes"]


class SessionError(Exception):
    """A request the session refuses, unchanged: ``status`` (HTTP) and ``message`` (what to do)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


def png_bytes(image: torch.Tensor) -> bytes:
    """PNG of a uint8 [3, H, W] image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image.permute(1, 2, 0).contiguous().cpu().numpy()).save(buf, format="PNG")
    return buf.getvalue()


def _find(env, cls):
    found = [t for t in env.transform if isinstance(t, cls)]
    if not found:
        raise ValueError(f"InspectionSession needs a {cls.__name__} in the env's stack (laqbl_rl.inspect.build)")
    return found[0]


class InspectionSession:
    """Args: ``env`` (B = 1, a stack with a :class:`HumanDetector`: :func:`.build.make_inspection_env`),
    ``policy`` (td -> td: writes ``action`` and ``query``), ``answer_timeout`` (s, ``None``: wait for ever),
    ``step_delay`` (s between steps, for a person to follow), ``max_episodes`` (``None``: no limit),
    ``log_path`` (JSON lines), ``control_idle_s`` and ``clock`` (for the control's expiry)."""

    def __init__(self, env, policy, *, answer_timeout: float | None = 300.0, step_delay: float = 0.0,
                 max_episodes: int | None = None, log_path=None, control_idle_s: float = 30.0, clock=time.monotonic):
        if env.batch_size[0] != 1:
            raise ValueError(f"InspectionSession runs one env (B = 1), got batch size {tuple(env.batch_size)}")
        if answer_timeout is not None and answer_timeout < 0:
            raise ValueError(f"answer_timeout must be >= 0 seconds (or None: wait for ever), got {answer_timeout}")
        self.env, self.policy = env, policy
        self.detector = _find(env, HumanDetector)
        self.belief_t = _find(env, BeliefProgression)
        self.detector.operator = self._ask
        self.answer_timeout, self.step_delay, self.max_episodes = answer_timeout, step_delay, max_episodes
        self.log_path = None if log_path is None else Path(log_path)
        self.control_idle_s, self.clock = control_idle_s, clock
        self.episodes: list[dict] = []
        self._cond = threading.Condition()
        self._closed = False
        self._thread: threading.Thread | None = None
        self._token, self._last_seen = None, 0.0
        self._query_id = 0
        self._pending: dict | None = None
        self._pending_png: bytes | None = None
        self._answer: dict | None = None
        self._next = False
        self._view_png: bytes | None = None
        self._snap: dict = {"status": "starting", "episode": 0, "task": None, "uncertain": None, "step": 0,
                            "max_steps": int(env.base_env.max_steps), "return": 0.0, "done": False,
                            "ended_by": None, "belief": [], "pruned_mass": 0.0, "position": None, "phase": None}
        self._answers: list[dict] = []
        self.error: str | None = None

    # -- the runner thread ---------------------------------------------------------------------------------
    def start(self) -> None:
        with self._cond:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="laqbl-inspect-episodes", daemon=True)
                self._thread.start()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=60)
        self.env.close(raise_if_closed=False)

    def _run(self) -> None:
        try:
            n = 0
            while self.max_episodes is None or n < self.max_episodes:
                if n > 0:
                    with self._cond:
                        self._cond.wait_for(lambda: self._next or self._closed)
                        self._next = False
                if self._closed:
                    break
                n += 1
                self._episode(n)
            self._publish({**self._snap, "status": "finished" if not self._closed else "stopped"})
        except Exception as e:  # noqa: BLE001 - shown on the page and kept for the caller
            self.error = f"{type(e).__name__}: {e}"
            traceback.print_exc()
            self._publish({**self._snap, "status": "error", "error": self.error})

    def _episode(self, n: int) -> None:
        with self._cond:
            self._answers = []
        td = self.env.reset()
        ret, step = 0.0, 0
        self._observe(n, td, step, ret, None)
        while True:
            with torch.no_grad():
                td = self.policy(td)
            td = self.env.step(td)
            nxt = td.get("next")
            ret += float(nxt.get(keys.REWARD).sum())
            step += 1
            ended = self._ended_by(nxt) if bool(nxt.get(keys.DONE).any()) else None
            if ended is None and self._closed:
                ended = "stopped"  # the server is shutting down: the episode ends here, logged as such
            self._observe(n, nxt, step, ret, ended)
            if ended is not None:
                break
            td = step_mdp(td)
            if self.step_delay:
                with self._cond:
                    self._cond.wait_for(lambda: self._closed, timeout=self.step_delay)
        self._log_episode()

    def _ended_by(self, nxt) -> str:
        if bool(nxt.get(OPERATOR_TIMED_OUT).any()):
            return "stopped" if self._closed else "operator timeout"
        if bool(nxt.get(keys.QUERY_FAILED).any()):
            return "query failure"
        if bool(nxt.get(keys.TERMINATED).any()):
            return "task decided: " + ("success" if bool(nxt.get(keys.SUCCESS).any()) else "failure")
        return "step limit"

    def _observe(self, n: int, td, step: int, ret: float, ended: str | None) -> None:
        ep = self.belief_t.episodes[0]
        base = self.env.base_env
        snap = {
            "status": "done" if ended else "running", "episode": n, "task": str(ep.task.formula),
            "uncertain": str(ep.task.uncertain), "step": step, "max_steps": int(base.max_steps),
            "return": ret, "done": ended is not None, "ended_by": ended,
            "belief": [{"formula": str(f), "weight": w} for f, w in
                       sorted(ep.belief.formulas().items(), key=lambda t: (-t[1], str(t[0])))],
            "pruned_mass": ep.belief.pruned_mass, "position": base.agent_pos[0].tolist(),
            "phase": int(td.get(keys.PHASE).reshape(-1)[0]) if keys.PHASE in td.keys() else None,
        }
        if ended is not None:
            snap["gauge"] = "abnormal" if bool(base.gauge_abnormal[0]) else "normal"
        png = png_bytes(td.get(keys.OBSERVATION)[0])
        with self._cond:
            self._view_png = png
        self._publish(snap)

    def _publish(self, snap: dict) -> None:
        with self._cond:
            self._snap = snap
            self._cond.notify_all()

    def _log_episode(self) -> None:
        s = self._snap
        record = {k: s.get(k) for k in ("episode", "task", "uncertain", "step", "return", "ended_by", "gauge",
                                        "belief", "pruned_mass")}
        record["answers"] = list(self._answers)
        record["time"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        with self._cond:
            self.episodes.append(record)
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            with self.log_path.open("a") as f:
                f.write(json.dumps(record) + "\n")
        print(f"[inspect] episode {record['episode']}: {record['ended_by']} after {record['step']} steps, return "
              f"{record['return']:.2f}, {len(record['answers'])} answers", flush=True)

    # -- the operator of the HumanDetector (called in the runner thread, inside env.step) ------------------
    def _ask(self, request: QueryRequest):
        png = None if request.observation is None else png_bytes(request.observation)
        with self._cond:
            if self._closed:
                return None
            self._query_id += 1
            qid = self._query_id
            self._pending = {"query_id": qid, "step": request.step, "group": list(request.group),
                             "timeout_s": self.answer_timeout}
            self._pending_png, self._answer = png, None
            self._cond.notify_all()
            self._cond.wait_for(lambda: self._answer is not None or self._closed, timeout=self.answer_timeout)
            answer, self._answer = self._answer, None
            self._pending, self._pending_png = None, None
            if answer is not None:
                self._answers.append(answer)
            self._cond.notify_all()
        return None if answer is None else answer["output"]

    # -- what the server calls (any thread) ----------------------------------------------------------------
    def _check_token(self, token: str | None) -> None:
        """Caller holds ``self._cond``."""
        if not token:
            raise SessionError(401, "no operator token: POST /api/connect first and send the token it returns in "
                                    "the X-Operator-Token header")
        if token != self._token or self._expired():
            raise SessionError(403, "this token does not control the session (another operator connected, or "
                                    "this one was idle too long): POST /api/connect again")
        self._last_seen = self.clock()

    def _expired(self) -> bool:
        return self._token is not None and self.clock() - self._last_seen > self.control_idle_s

    def connect(self, token: str | None = None) -> str:
        with self._cond:
            if self._token is not None and not self._expired() and token != self._token:
                raise SessionError(409, "another operator already controls this inspection: only one page may "
                                        "answer at a time. Close the other page (or wait until it has been idle "
                                        f"{self.control_idle_s:.0f} s), then reload this one")
            if token != self._token or self._token is None or self._expired():
                self._token = secrets.token_urlsafe(16)
            self._last_seen = self.clock()
            return self._token

    def disconnect(self, token: str | None) -> None:
        with self._cond:
            self._check_token(token)
            self._token = None

    def answer(self, token: str | None, query_id: int, option: str) -> dict:
        with self._cond:
            self._check_token(token)
            if option not in OPTION_IDS:
                raise SessionError(422, f"unknown option {option!r}; choose one of {list(OPTION_IDS)}")
            if self._pending is None:
                raise SessionError(409, f"no query is pending (query {query_id} was not asked, already answered or "
                                        "timed out): answer only while the page shows a pending query")
            if query_id != self._pending["query_id"]:
                raise SessionError(409, f"query {query_id} is not the pending one: answer query "
                                        f"{self._pending['query_id']}")
            self._answer = {"query_id": query_id, "step": self._pending["step"], "option": option,
                            "output": option_output(option)}
            self._pending, self._pending_png = None, None  # answered: a second answer to it is refused
            self._cond.notify_all()
            return dict(self._answer)

    def next_episode(self, token: str | None) -> None:
        with self._cond:
            self._check_token(token)
            if not self._snap.get("done"):
                raise SessionError(409, "the episode is not over yet: 'next episode' starts one after the current "
                                        "one ended")
            if self.max_episodes is not None and self._snap["episode"] >= self.max_episodes:
                raise SessionError(409, f"all {self.max_episodes} episodes of this session are done (--episodes)")
            if self._snap.get("status") != "done":
                raise SessionError(409, f"the session has {self._snap.get('status')}: restart the server for more "
                                        "episodes")
            self._next = True
            self._cond.notify_all()

    def state(self, token: str | None = None) -> dict:
        with self._cond:
            if token and token == self._token and not self._expired():
                self._last_seen = self.clock()
            you = bool(token) and token == self._token and not self._expired()
            return {**self._snap, "pending": None if self._pending is None else dict(self._pending),
                    "answers": list(self._answers), "episodes_done": len(self.episodes),
                    "max_episodes": self.max_episodes, "controlled": self._token is not None and not self._expired(),
                    "you_control": you, "options": [{"id": o.id, "label": o.label, "output": o.output}
                                                    for o in ANSWER_OPTIONS]}

    def view_png(self) -> bytes | None:
        with self._cond:
            return self._view_png

    def query_png(self, query_id: int) -> bytes:
        with self._cond:
            if self._pending is None or self._pending["query_id"] != query_id or self._pending_png is None:
                raise SessionError(404, f"query {query_id} is not pending: its image is gone")
            return self._pending_png

    def wait_until(self, predicate, timeout: float = 120.0) -> dict:
        """Block until ``predicate(state())`` holds (tests, scripts); ``TimeoutError`` after ``timeout`` s."""
        with self._cond:
            ok = self._cond.wait_for(lambda: predicate(self.state()) or self.error is not None, timeout=timeout)
        st = self.state()
        if self.error is not None:
            raise RuntimeError(f"the episode runner failed: {self.error}")
        if not ok:
            raise TimeoutError(f"the session did not reach the expected state in {timeout} s; it is at {st}")
        return st
