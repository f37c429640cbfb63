"""Tests of the human operator as the event detector: ``HumanDetector`` (laqbl_rl.transforms.human_detector), the
inspection session and its FastAPI app (laqbl_rl.inspect), and the page in a real headless Chromium.

They render the pipe scene (the [pipe] extra and a Vulkan driver, as tests/test_pipe_env.py; ``render="cache"``:
the 48 80x60 images, once per process) and use the [inspect] extra (fastapi, uvicorn, selenium, httpx) and
Debian's chromium + chromium-driver (``make test`` installs them: scripts/install_chromium.sh). The episodes are
driven by a scripted policy on a fixed task (laqbl_rl.inspect.demo) so that the belief after the answers can be
computed by hand with Eq. 2 (laqbl_rl.belief.Belief); one test runs a checkpoint's learned policies.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fastapi.testclient import TestClient
from torchrl.envs.utils import step_mdp

from laqbl_rl import keys
from laqbl_rl.belief import Belief
from laqbl_rl.inspect import option_output
from laqbl_rl.inspect.__main__ import build_parser, main
from laqbl_rl.inspect.build import load_inspection, make_inspection_env
from laqbl_rl.inspect.demo import DEMO_TASK, GaugeVisits, demo_sampler
from laqbl_rl.inspect.server import ThreadedServer, create_app
from laqbl_rl.inspect.session import InspectionSession
from laqbl_rl.ltl import parse
from laqbl_rl.transforms.human_detector import OPERATOR_ASKED, OPERATOR_TIMED_OUT, check_answer

GAUGE_QUERY_STEPS = (2, 6)  # GaugeVisits(2): up to the gauge, query (step 2); down, up, query (step 6)
CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


def expected_belief(outputs) -> dict[str, float]:
    """Eq. 2 by hand: DEMO_TASK's belief after the gauge answers ``outputs`` (O dicts), formula text -> weight."""
    b = Belief(parse(DEMO_TASK[0]), parse(DEMO_TASK[1]))
    for o in outputs:
        b.update([(frozenset({p}), o[p]) for p in ("normal", "abnormal") if o[p] > 0])
    return {str(f): w for f, w in b.formulas().items()}


def assert_belief(shown: dict[str, float], outputs) -> None:
    want = expected_belief(outputs)
    assert set(shown) == set(want)
    for f, w in want.items():
        assert shown[f] == pytest.approx(w, abs=1e-6)  # O goes through float32 in the stack


def demo_env(operator=None, max_steps=12):
    return make_inspection_env("ours", 0, operator=operator, task_sampler=demo_sampler(), max_steps=max_steps)


def run_episode(env, policy):
    td, steps = env.reset(), []
    while True:
        td = env.step(policy(td))
        steps.append(td.get("next").clone())
        if bool(td.get(("next", keys.DONE)).any()):
            return steps
        td = step_mdp(td)


# -- the transform ------------------------------------------------------------------------------------------
def test_human_detector_asks_only_on_queried_gauge_steps_and_its_answers_drive_the_belief():
    answers = [option_output("normal"), option_output("probably_abnormal")]
    requests = []

    def operator(request):
        requests.append(request)
        return answers[len(requests) - 1]

    env = demo_env(operator)
    steps = run_episode(env, GaugeVisits(2))
    assert [r.step for r in requests] == list(GAUGE_QUERY_STEPS)  # not on the unqueried gauge visit (step 9)
    assert all(r.group == ("normal", "abnormal") and r.env == 0 for r in requests)
    assert requests[0].observation.dtype == torch.uint8 and tuple(requests[0].observation.shape) == (3, 60, 80)
    asked = [i + 1 for i, s in enumerate(steps) if bool(s.get(OPERATOR_ASKED).any())]
    assert asked == list(GAUGE_QUERY_STEPS)
    out = steps[GAUGE_QUERY_STEPS[1] - 1].get(keys.DETECTOR_OUTPUT)[0]
    assert out[:2].tolist() == pytest.approx([0.25, 0.75]) and float(out[2:].sum()) == 0.0  # normal, abnormal first
    assert steps[-1].get(keys.TRUNCATED).all() and not steps[-1].get(OPERATOR_TIMED_OUT).any()
    belief = env.transform[-1].episodes[0].belief
    assert_belief({str(f): w for f, w in belief.formulas().items()}, answers)


class QueryActionScript:
    """td -> td for a ``QueryAsAction`` stack (action 4 = query): replays ``actions``, then moves down / up."""

    def __init__(self, actions):
        self.actions, self.t = list(actions), 0

    def __call__(self, td):
        action = self.actions[self.t] if self.t < len(self.actions) else (2 if self.t % 2 else 0)
        self.t += 1
        td.set(keys.ACTION, torch.tensor([action]))
        return td


@pytest.mark.parametrize("method, policy, asked_at", [
    ("ltl2action", lambda: GaugeVisits(2), [2, 6]),
    ("regular_query", lambda: GaugeVisits(0), [2, 6, 10]),  # every query step reaches the detector
    ("query_action", lambda: QueryActionScript([0, 4, 0, 2, 4]), [2, 5]),  # up, query, up (tee), down, query
])
def test_human_detector_fits_every_methods_query_transform(method, policy, asked_at):
    steps_asked = []
    env = make_inspection_env(method, 0, operator=lambda r: steps_asked.append(r.step) or option_output("normal"),
                              task_sampler=demo_sampler(), max_steps=12, query_failure_prob=0.0)
    run_episode(env, policy())  # (regular_query also queries the empty start cell: no query failure here)
    assert steps_asked == asked_at


def test_human_detector_without_answer_ends_the_episode_truncated():
    env = demo_env(lambda request: None)
    steps = run_episode(env, GaugeVisits(2))
    last = steps[-1]
    assert len(steps) == GAUGE_QUERY_STEPS[0]  # ended at the first query
    assert last.get(OPERATOR_TIMED_OUT).all() and last.get(keys.TRUNCATED).all() and last.get(keys.DONE).all()
    assert not last.get(keys.TERMINATED).any() and float(last.get(keys.REWARD).sum()) == 0.0
    assert last.get(keys.DETECTOR_OUTPUT)[0, -1] == 1.0  # O = null: the belief is unchanged
    assert {str(f): w for f, w in env.transform[-1].episodes[0].belief.formulas().items()} == {
        str(parse(DEMO_TASK[0])): 1.0}


def test_human_detector_refuses_bad_answers_and_a_missing_operator():
    group = ("normal", "abnormal")
    assert check_answer({"normal": 0.75, "abnormal": 0.25}, group) == {"normal": 0.75, "abnormal": 0.25, "null": 0.0}
    for bad, what in (({"normal": 0.7, "abnormal": 0.2}, "sum to 1"), ({"tee": 1.0}, "not among"),
                      ({"normal": -0.5, "abnormal": 1.5}, ">= 0"), ([0.5, 0.5], "mapping")):
        with pytest.raises(ValueError, match=what):
            check_answer(bad, group)
    with pytest.raises(ValueError, match="sum to 1"):
        run_episode(demo_env(lambda request: {"normal": 0.9}), GaugeVisits(1))
    with pytest.raises(RuntimeError, match="has no operator"):
        run_episode(demo_env(None), GaugeVisits(1))


def test_human_detector_imports_no_envs_models_or_training():
    code = ("import sys, laqbl_rl.transforms.human_detector; "
            "bad = [m for m in sys.modules if m.split('.')[:2] in (['laqbl_rl', 'envs'], ['laqbl_rl', 'models'], "
            "['laqbl_rl', 'training'])]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


# -- the API -------------------------------------------------------------------------------------------------
def pending_is(query_id):
    return lambda st: st["pending"] is not None and st["pending"]["query_id"] == query_id


def test_api_answers_refuses_bad_input_and_a_second_operator(tmp_path):
    session = InspectionSession(demo_env(), GaugeVisits(2), answer_timeout=None, log_path=tmp_path / "log.jsonl")
    with TestClient(create_app(session)) as client:
        token = client.post("/api/connect").json()["token"]
        me = {"X-Operator-Token": token}
        second = client.post("/api/connect")
        assert second.status_code == 409 and "another operator already controls" in second.json()["error"]
        assert client.post("/api/connect", json={"token": token}).json()["token"] == token  # a reload keeps it

        st = session.wait_until(pending_is(1))
        assert st["pending"]["step"] == GAUGE_QUERY_STEPS[0] and st["you_control"] is False  # no token sent
        assert client.get("/api/query/1.png").content[:8] == b"\x89PNG\r\n\x1a\n"
        bad = [
            (client.post("/api/answer", json={"query_id": 1, "option": "normal"}), 401, "no operator token"),
            (client.post("/api/answer", json={"query_id": 1, "option": "normal"}, headers={"X-Operator-Token": "x"}),
             403, "does not control"),
            (client.post("/api/answer", json={"query_id": 1, "option": "maybe"}, headers=me), 422, "unknown option"),
            (client.post("/api/answer", json={"query_id": 7, "option": "normal"}, headers=me), 409, "not the pending"),
            (client.post("/api/answer", content=b"{not json", headers={**me, "Content-Type": "application/json"}),
             422, "malformed request"),
            (client.post("/api/answer", json={"option": "normal"}, headers=me), 422, "query_id"),
            (client.post("/api/answer", json={"query_id": "1", "option": "normal"}, headers=me), 422, "query_id"),
            (client.post("/api/answer", json={"query_id": 1, "option": "normal", "x": 1}, headers=me), 422,
             "Extra inputs"),
            (client.post("/api/next", headers=me), 409, "not over"),
        ]
        for response, status, text in bad:
            assert response.status_code == status, response.text
            assert text in response.json()["error"]
        st = client.get("/api/state", headers=me).json()
        assert st["pending"]["query_id"] == 1 and st["answers"] == [] and st["step"] == GAUGE_QUERY_STEPS[0] - 1
        assert st["you_control"] is True

        ok = client.post("/api/answer", json={"query_id": 1, "option": "normal"}, headers=me)
        assert ok.status_code == 200 and ok.json()["accepted"]["output"] == option_output("normal")
        again = client.post("/api/answer", json={"query_id": 1, "option": "abnormal"}, headers=me)
        assert again.status_code == 409  # answered already: query 2 or nothing is pending
        session.wait_until(pending_is(2))
        assert client.get("/api/query/1.png").status_code == 404
        client.post("/api/answer", json={"query_id": 2, "option": "probably_abnormal"}, headers=me)
        st = session.wait_until(lambda s: s["done"])
        late = client.post("/api/answer", json={"query_id": 2, "option": "normal"}, headers=me)
        assert late.status_code == 409 and "no query is pending" in late.json()["error"]
        assert client.get("/api/view.png").content[:4] == b"\x89PNG"
    assert st["ended_by"] == "step limit" and [a["option"] for a in st["answers"]] == ["normal", "probably_abnormal"]
    outputs = [option_output("normal"), option_output("probably_abnormal")]
    assert_belief({b["formula"]: b["weight"] for b in st["belief"]}, outputs)
    (record,) = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert record["ended_by"] == "step limit" and len(record["answers"]) == 2
    assert record["gauge"] in ("normal", "abnormal") and record["belief"] == st["belief"]


def test_timeout_ends_the_episode_cleanly_and_logs_it(tmp_path):
    log = tmp_path / "log.jsonl"
    session = InspectionSession(demo_env(), GaugeVisits(2), answer_timeout=0.0, log_path=log, max_episodes=2)
    with TestClient(create_app(session)) as client:
        me = {"X-Operator-Token": client.post("/api/connect").json()["token"]}
        st = session.wait_until(lambda s: s["done"])
        assert st["ended_by"] == "operator timeout" and st["step"] == GAUGE_QUERY_STEPS[0]
        assert st["belief"] == [{"formula": str(parse(DEMO_TASK[0])), "weight": 1.0}] and st["return"] == 0.0
        assert client.post("/api/next", headers=me).status_code == 200
        session.wait_until(lambda s: s["episode"] == 2 and s["done"])
        refused = client.post("/api/next", headers=me)
        assert refused.status_code == 409 and "all 2 episodes" in refused.json()["error"]
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(r["episode"], r["ended_by"], r["step"], r["answers"]) for r in records] == [
        (1, "operator timeout", 2, []), (2, "operator timeout", 2, [])]
    assert records[0]["task"] == str(parse(DEMO_TASK[0]))


def test_control_is_released_by_disconnect_or_idleness():
    now = [0.0]
    session = InspectionSession(demo_env(), GaugeVisits(0), control_idle_s=30.0, clock=lambda: now[0])
    client = TestClient(create_app(session))  # no `with`: the episodes do not start
    a = client.post("/api/connect").json()["token"]
    assert client.post("/api/connect").status_code == 409
    now[0] = 20.0
    assert client.get("/api/state", headers={"X-Operator-Token": a}).json()["you_control"]  # contact keeps it
    now[0] = 45.0
    assert client.post("/api/connect").status_code == 409
    now[0] = 80.0  # a idle for 60 s > 30 s
    b = client.post("/api/connect").json()["token"]
    assert b != a and client.post("/api/disconnect", headers={"X-Operator-Token": a}).status_code == 403
    assert client.post("/api/disconnect", headers={"X-Operator-Token": b}).status_code == 200
    assert client.post("/api/connect").status_code == 200
    session.close()


# -- a checkpoint's learned policies and the command line -------------------------------------------------------
def write_pipe_checkpoint(path):
    """An untrained agent for the pipe config, saved as the trainer saves (frames 0)."""
    from laqbl_rl.training.build import build_models, make_env_for
    from laqbl_rl.training.checkpoint import rng_state, save_checkpoint
    from laqbl_rl.training.config import from_dict, to_dict

    cfg = from_dict({"env": {"name": "pipe", "num_envs": 1, "render": "cache", "num_workers": 0},
                     "collector": {"frames_per_batch": 128, "async_collection": False}})
    env = make_env_for(cfg, 1, 0)
    models = build_models(cfg, env)
    save_checkpoint(path, {"models": models.state_dict(), "frames": 0, "updates": 0, "optimizers": {},
                           "rng": rng_state(), "config": to_dict(cfg)})
    env.close()
    return models


def test_checkpoint_policies_run_an_episode_and_the_cli_refuses_bad_input(tmp_path, capsys):
    ckpt = tmp_path / "checkpoint.pt"
    models = write_pipe_checkpoint(ckpt)
    env, policy, info = load_inspection(ckpt, max_steps=30)
    assert info["method"] == "ours" and info["settings"]["max_steps"] == 30
    td = policy(env.reset())
    assert {"action", "query", "action_log_prob"} <= set(td.keys())
    reference = models.policy(td.clone().exclude("action", "query"))
    assert torch.allclose(td.get("action_logits"), reference.get("action_logits"))  # the checkpoint's weights
    session = InspectionSession(env, policy, answer_timeout=0.0)
    session.start()
    st = session.wait_until(lambda s: s["done"])
    session.close()
    assert 0 < st["step"] <= 30 and st["ended_by"] in ("step limit", "operator timeout", "query failure",
                                                       "task decided: success", "task decided: failure")

    assert build_parser().parse_args(["--checkpoint", "x"]).host == "127.0.0.1"
    grid_checkpoint = Path(__file__).resolve().parents[1] / "docs" / "checkpoints" / "table1_ours_seed0.pt"
    assert main(["--checkpoint", str(grid_checkpoint)]) == 2
    assert "the inspection page is for the pipe scene" in capsys.readouterr().err
    assert main(["--checkpoint", str(tmp_path / "missing.pt")]) == 2
    assert "no checkpoint at" in capsys.readouterr().err
    assert main(["--checkpoint", str(ckpt), "--answer-timeout", "0"]) == 2
    assert "--answer-timeout must be > 0" in capsys.readouterr().err


# -- the page in a real browser -----------------------------------------------------------------------------------
def chromium(tmp_path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 f"--user-data-dir={tmp_path / 'chromium-profile'}", "--window-size=1300,950"):
        opts.add_argument(flag)
    return webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))


def test_browser_answers_two_queries_and_the_belief_follows_eq2(tmp_path):
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    session = InspectionSession(demo_env(), GaugeVisits(2), answer_timeout=None)
    with ThreadedServer(create_app(session)) as server:
        driver = chromium(tmp_path)
        try:
            wait = WebDriverWait(driver, 120, ignored_exceptions=(StaleElementReferenceException,))
            driver.get(server.url)
            wait.until(lambda d: "you control" in d.find_element(By.ID, "control").text)

            def pending(qid):
                def ready(d):
                    el = d.find_elements(By.ID, "query-id")
                    button = d.find_element(By.CSS_SELECTOR, "button.answer[data-option='normal']")
                    return el and el[0].get_attribute("data-query-id") == str(qid) and button.is_enabled()
                return ready

            wait.until(pending(1))
            viewport = driver.find_element(By.ID, "viewport")
            viewport.send_keys("+", Keys.ARROW_LEFT)  # zoom 1.25x, then shift right by 24 px
            style = driver.find_element(By.ID, "view").get_attribute("style")
            assert "scale(1.25)" in style and "translate(24px, 0px)" in style
            driver.find_element(By.CSS_SELECTOR, "button.answer[data-option='normal']").click()
            wait.until(pending(2))
            viewport.send_keys("4")  # key 4: "probably abnormal"
            wait.until(lambda d: d.find_element(By.ID, "done").text == "yes")
            # the page re-renders its tables while it polls: read each inside the wait, which retries a read
            # that met a replaced (stale) element
            shown = wait.until(lambda d: {r.get_attribute("data-formula"): float(r.get_attribute("data-weight"))
                                          for r in d.find_elements(By.CSS_SELECTOR, "#belief tbody tr")} or None)
            log = wait.until(lambda d: [li.text for li in d.find_elements(By.CSS_SELECTOR, "#answer-log li")] or None)
            task = driver.find_element(By.ID, "task").text
            # read inside a wait as well (a full-suite run once read "\u2013" here right after done="yes"); a page
            # that never shows the step limit still fails, by the wait's timeout with this message
            ended = wait.until(lambda d: d.find_element(By.ID, "ended-by").text.startswith("step limit"),
                               "the page never showed 'step limit' under 'ended by'")
        finally:
            driver.quit()
    assert ended and task == str(parse(DEMO_TASK[0]))
    assert len(log) == 2 and "normal" in log[0] and "probably_abnormal" in log[1]
    assert_belief(shown, [option_output("normal"), option_output("probably_abnormal")])
