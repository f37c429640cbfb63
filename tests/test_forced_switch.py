"""scripts/forced_switch.py: the first K moves after an uncertain (Beginner) ab reading are the scripted
reactive policy's, the rest the given policy's (docs/reactivity_log.md, "Starts beside the ab cell")."""

from _scripts import load_script

from laqbl_rl.envs import make_grid_env
from laqbl_rl.evaluate import evaluate
from laqbl_rl.policies import ScriptedPolicy


def _run(behaviour: str, k: int, p_expert: float, episodes: int = 24):
    env = make_grid_env(8, "ours", 3, p_expert=p_expert, query_failure_prob=0.0, depth="2")
    policy = load_script("forced_switch").forced(env, ScriptedPolicy(env, behaviour), k, 0.9)
    summary = evaluate(env, policy, episodes, seed=5)
    env.close()
    return policy, summary


def test_the_script_makes_exactly_k_moves_after_each_beginner_reading():
    policy, summary = _run("reactive", 2, p_expert=0.0)
    assert policy.readings >= 24  # every Beginner episode of the reactive policy reads an ab cell
    # each switch is longer than two moves; an env's last episode may be cut when the evaluation stops
    assert 2 * policy.readings - 8 <= policy.guided_moves <= 2 * policy.readings
    _, alone = _run("reactive", 0, p_expert=0.0)
    assert summary["return_mean"] == alone["return_mean"]  # the forced moves are reactive's own moves


def test_no_forced_moves_after_an_expert_reading():
    policy, _ = _run("reactive", 1000, p_expert=1.0)
    assert policy.readings == 0 and policy.guided_moves == 0


def test_forcing_the_whole_switch_turns_through_into_the_switch():
    """``through`` follows a branch after a Beginner reading (switched share 0); with the script's moves after
    the reading (its queries stay through's, which query only at through's target, so the episode ends when
    that target is reached or at the timeout) it never completes a branch of the uncertain disjunct."""
    _, alone = _run("through", 0, p_expert=0.0)
    policy, forced = _run("through", 1000, p_expert=0.0)
    assert alone["beginner/switched_after_ab"] == 0.0 and alone["end/wrong_branch"] > 0.2
    assert policy.guided_moves > policy.readings
    assert forced["end/wrong_branch"] == 0.0


def test_backward_goal_at_l0_is_the_whole_switch_and_event_stops_at_the_next_event():
    """``--backward goal --forced 0``: every move after the reading is the script's, to ``l`` and on to ``c``, as
    ``--forced 1000`` (the same return); ``--backward event --forced 0`` stops at ``l``, so it guides fewer moves
    per reading."""
    env = make_grid_env(8, "ours", 3, p_expert=0.0, query_failure_prob=0.0, depth="2")
    script = load_script("forced_switch")
    out = {}
    for name, args in (("goal", (0, 0.9, "direct", "goal")), ("event", (0, 0.9, "direct", "event")),
                       ("whole", (1000, 0.9))):
        policy = script.forced(env, ScriptedPolicy(env, "reactive"), *args)
        out[name] = policy, evaluate(env, policy, 24, seed=5)
    env.close()
    assert out["goal"][1]["return_mean"] == out["whole"][1]["return_mean"]
    goal, event = out["goal"][0], out["event"][0]
    assert goal.readings >= 24 and event.readings >= 24
    assert event.guided_moves / event.readings < goal.guided_moves / goal.readings
