"""collector.guided_switch_prob (training.guided): the scripted reactive policy makes the first moves after a
Beginner reading in that share of the episodes, and the action actor's PPO leaves those moves out."""

import pytest
import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.methods import MOVE_PHASE
from laqbl_rl.policies import ScriptedPolicy
from laqbl_rl.training import from_dict
from laqbl_rl.training.config import ConfigError
from laqbl_rl.training.guided import GUIDED, GuidedSwitch


def _rollout(p_expert: float, prob: float, max_moves: int, steps: int = 400):
    env = make_grid_env(8, "ours", 3, p_expert=p_expert, query_failure_prob=0.0, depth="2")
    inner = ScriptedPolicy(env, "reactive")
    policy = GuidedSwitch(env, inner, prob, max_moves, seed=1)
    td = env.rollout(steps, policy, break_when_any_done=False, auto_reset=True)
    env.close()
    return td


def test_guided_moves_follow_a_beginner_reading_and_are_counted_per_episode():
    td = _rollout(p_expert=0.0, prob=1.0, max_moves=2)
    guided, phase = td.get(GUIDED), td.get(keys.PHASE)
    assert guided.any()
    assert (phase[guided] == MOVE_PHASE).all()  # never a query step
    uncertain = td.get(keys.BELIEF_WEIGHTS).max(-1).values < 0.9
    assert uncertain[guided].all()  # only after the Beginner's 0.5 / 0.5 reading
    # per episode (env row, cut at each step_count == 0), 1 or 2 guided moves: once per reading, then the agent
    steps = td.get(keys.STEP_COUNT).squeeze(-1)
    for row in range(td.shape[0]):
        starts = (steps[row] == 0).nonzero().squeeze(-1).tolist() + [td.shape[1]]
        for a, b in zip(starts[:-1], starts[1:]):
            n = int(guided[row, a:b].sum())
            read = bool(uncertain[row, a:b].any())
            assert n <= 2 and (n >= 1 or not read or b == td.shape[1])


def test_no_guidance_after_an_expert_reading_or_at_prob_zero():
    assert not _rollout(p_expert=1.0, prob=1.0, max_moves=6).get(GUIDED).any()
    assert not _rollout(p_expert=0.0, prob=0.0, max_moves=6).get(GUIDED).any()


def test_the_action_actor_leaves_the_guided_moves_out(monkeypatch):
    """``trainer._advantages`` hands decision_point_gae the action actor's own steps minus the guided ones;
    the query actor's are unchanged."""
    from laqbl_rl.training import trainer as tm

    seen = {}

    def capture(reward, done, own, *args):
        seen.setdefault("own", []).append(own.clone())
        z = torch.zeros_like(reward)
        return z, z, torch.ones_like(own)

    monkeypatch.setattr(tm, "decision_point_gae", capture)
    b, t = 2, 6
    phase = torch.tensor([[0, 1] * 3] * b)
    guided = torch.zeros(b, t, dtype=torch.bool)
    guided[0, 2] = guided[1, 4] = True
    batch = TensorDict({keys.PHASE: phase, GUIDED: guided, "next": TensorDict(
        {keys.REWARD: torch.zeros(b, t, 1), keys.DONE: torch.zeros(b, t, 1, dtype=torch.bool),
         keys.PHASE: 1 - phase}, [b, t])}, [b, t])

    class _Ln:
        key, trunk = "action", type("T", (), {"in_keys": [keys.PHASE]})()

        def value(self, td):
            return td.set(f"{self.key}_value", torch.zeros(td.shape[0], 1))

    cfg = from_dict({})
    for phase_of in (MOVE_PHASE, 1):
        ln = _Ln()
        ln.phase, ln.key = phase_of, "action" if phase_of == MOVE_PHASE else "query"
        tm._advantages(batch, ln, cfg)
    assert torch.equal(seen["own"][0], (phase == MOVE_PHASE) & ~guided)
    assert torch.equal(seen["own"][1], phase == 1)


def test_scripted_policy_declares_its_keys_and_bad_move_counts_are_refused():
    env = make_grid_env(2, "ours", 0)
    script = ScriptedPolicy(env, "reactive")
    assert script.in_keys == [keys.PHASE] and script.out_keys == [keys.ACTION, keys.QUERY]
    for prob, lo, hi in ((1.5, 1, 2), (0.5, 3, 2), (0.5, -1, 2)):
        with pytest.raises(ValueError, match="GuidedSwitch needs prob in"):
            GuidedSwitch(env, script, prob, hi, min_moves=lo)


def test_guided_switches_are_checked_at_the_door():
    base = {"collector": {"async_collection": False}}
    for bad in (-0.1, 1.5):
        with pytest.raises(ConfigError, match="guided_switch_prob=.*a probability"):
            from_dict({"collector": {"async_collection": False, "guided_switch_prob": bad}})
    with pytest.raises(ConfigError, match="guided_switch_max_moves must be >= 1"):
        from_dict({"collector": {"async_collection": False, "guided_switch_prob": 0.5, "guided_switch_max_moves": 0}})
    with pytest.raises(ConfigError, match="needs collector.async_collection=false"):
        from_dict({"collector": {"guided_switch_prob": 0.5}})
    with pytest.raises(ConfigError, match="has no belief"):
        from_dict({"method": "ltl2action", "collector": {"async_collection": False, "guided_switch_prob": 0.5}})
    assert from_dict({**base, "collector": {"async_collection": False, "guided_switch_prob": 0.5}}) \
        .collector.guided_switch_prob == 0.5


def test_a_run_with_guided_switches_trains_and_logs_their_share(tmp_path):
    """The trainer collects with the guided policy (its moves are logged as a share of the moves) and the run's
    checkpoint evaluates as any other (evaluation never guides)."""
    import csv

    from laqbl_rl.training import train

    cfg = from_dict({"seed": 1, "env": {"num_envs": 8, "depth": "2", "p_expert": 0.0, "query_failure_prob": 0.0},
                     "collector": {"frames_per_batch": 1024, "total_frames": 2048, "async_collection": False,
                                   "guided_switch_prob": 1.0},
                     "logger": {"progress_bar": False, "log_dir": str(tmp_path)}})
    out = train(cfg)
    assert out["frames"] == 2048 and 0.0 <= out["train/guided_move_share"] < 1.0
    with open(tmp_path / cfg.run_name / "logs" / "scalars" / "train" / "guided_move_share.csv", newline="") as f:
        assert [int(step) for step, _ in csv.reader(f)] == [1024, 2048]
