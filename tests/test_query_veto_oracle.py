"""scripts/query_veto_oracle.py: evaluate a checkpoint with its fatal queries vetoed (docs/reactivity_log.md,
"The loss is in one query")."""

from pathlib import Path

from _scripts import load_script

CHECKPOINT = Path(__file__).resolve().parents[1] / "docs" / "checkpoints" / "fig3b_ours_seed0.pt"


def _script():
    return load_script("query_veto_oracle")


def test_run_vetoes_and_the_vetoed_agent_never_ends_on_a_light_branch():
    s = _script()
    plain = s.run(str(CHECKPOINT), episodes=16, seed=10000, num_envs=8, p_expert=1.0, veto=False, threshold=0.5)
    vetoed = s.run(str(CHECKPOINT), episodes=16, seed=10000, num_envs=8, p_expert=1.0, veto=True, threshold=0.5)
    assert plain["episodes"] == vetoed["episodes"] == 16
    assert plain["vetoes_per_episode"] == 0.0
    # the committed plateau checkpoint ends some Expert episodes on the light branch; with the veto, a
    # wrong-branch end needs the 5% misleading reading, whose heavy branch is the wrong one
    assert vetoed["vetoes_per_episode"] > 0.0
    assert vetoed["end/wrong_branch"] < plain["end/wrong_branch"]
