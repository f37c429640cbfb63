"""A human operator as the pipe scene's event detector: a local web page (the paper's interactive
demonstration, Section VI.C; Discussion: "a workflow with several options and the corresponding uncertainty").

    make inspect CHECKPOINT=runs/pipe_ours_seed0/checkpoint.pt
    python -m laqbl_rl.inspect --checkpoint CKPT [--host 127.0.0.1 --port 8000 --answer-timeout 300]

then open http://127.0.0.1:8000/. The server (FastAPI + uvicorn, bound to 127.0.0.1 unless ``--host`` says
otherwise) runs pipe episodes with the checkpoint's learned action and query policies. When the query policy
queries the detector on the gauge, the episode waits for the operator: the page shows the hand camera's view
(the env's 80x60 image, which the operator can shift and zoom in the page: drag / arrow keys / WASD, mouse
wheel / +/-; the real camera does not move: the arm stays on its cell's viewpoint, as the policy sees it),
and five answers, each a detector output O over ``{normal, abnormal, null}`` (the table: :mod:`.options`; the
Expert's 0.95/0.05, the Beginner's 0.5/0.5, and half-way between). The answer is O of that query in the same stack
as training (:class:`~laqbl_rl.transforms.human_detector.HumanDetector` -> QueryTurns -> BeliefProgression, Eq. 2).
The page shows the task, the belief (each formula and its weight) and the episode's
progress (step, return, done). Without an answer within ``--answer-timeout`` seconds the episode ends cleanly
(truncated, logged with ``ended_by: "operator timeout"``). One page controls the session at a time; a second
gets a 409 with the reason. Episodes are logged as JSON lines (``--log``).

Modules: :mod:`.options` (the answers), :mod:`.build` (env stack and checkpoint), :mod:`.session` (episodes,
the operator's queue, control), :mod:`.server` (the FastAPI app and its routes), ``static/`` (the page),
:mod:`.demo` (a scripted gauge-visiting policy and a fixed task, for tests and the README's screenshot).
"""

from .options import ANSWER_OPTIONS, OPTION_IDS, option_output

__all__ = ["ANSWER_OPTIONS", "OPTION_IDS", "option_output"]
