"""The objective check (issue 8; README, "The objective check"): the training recipe's default config must
reward the paper's reactive behaviour, or no training can find it.

The discounted value from the episode start of the scripted policies (laqbl_rl.objective), under the
discount of ``recipes/config_grid.yaml``, on the same episodes for every policy (common random numbers):

* p_expert 0.5 (the paper's Fig. 3(b) / Table I): ``reactive`` beats ``through``, ``avoid`` and ``switch``
  (read the ab cell, then go round whatever the reading) by >= 5%;
* Beginner only (p_expert 0): after a 0.5/0.5 reading at the ab cell, switching to the other disjunct
  (``reactive``) beats continuing through by >= 5%. ``avoid`` is best there by design (it never spends
  the steps to the ab cell), which the test records too; ``switch`` is ``reactive`` there, step for step.

A negative control shows that the check can fail: the previous default (gamma 0.94 per env step) ties
through and reactive.
"""

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from laqbl_rl.objective import objective_table
from laqbl_rl.training import from_dict

RECIPE = Path(__file__).resolve().parent.parent / "recipes" / "config_grid.yaml"
EPISODES = 300
OLD = (0.94, "per_step")  # the default before issue 8
MARGIN = 1.05


def _recipe_default():
    data = OmegaConf.to_container(OmegaConf.load(RECIPE), resolve=False)
    data.pop("hydra", None)
    return from_dict(data)


@pytest.fixture(scope="module")
def recipe():
    return _recipe_default()


@pytest.fixture(scope="module")
def tables(recipe):
    """{p_expert: {policy: {discount: value}}}, one rollout per policy and detector setting."""
    default = (recipe.loss.gamma, recipe.loss.discount)
    return {p: objective_table([default, OLD], EPISODES, seed=4242, p_expert=p, query_failure_prob=0.0,
                               bonus=recipe.env.bonus) for p in (recipe.env.p_expert, 0.0)}


def _values(tables, p_expert, discount):
    return {name: row[discount] for name, row in tables[p_expert].items()}


def test_reactive_is_worth_clearly_more_with_the_default_discount(recipe, tables):
    assert recipe.env.p_expert == 0.5
    v = _values(tables, 0.5, (recipe.loss.gamma, recipe.loss.discount))
    assert v["reactive"] >= MARGIN * v["through"], v
    assert v["reactive"] >= MARGIN * v["avoid"], v
    assert v["reactive"] >= MARGIN * v["switch"], v  # following an Expert's reading is worth it


def test_after_a_beginner_reading_switching_beats_continuing(recipe, tables):
    v = _values(tables, 0.0, (recipe.loss.gamma, recipe.loss.discount))
    assert v["reactive"] >= MARGIN * v["through"], v
    assert v["avoid"] >= v["reactive"], v  # by design: with a Beginner only, never visiting ab is best
    assert v["switch"] == v["reactive"], v  # a 0.5/0.5 reading is never confident: the same episodes


def test_the_check_fails_for_the_old_per_step_discount(tables):
    v = _values(tables, 0.5, OLD)
    assert v["reactive"] < MARGIN * v["through"], v


def test_evaluate_reports_the_discounted_return(capsys):
    """``python -m laqbl_rl.evaluate --gamma G --discount C`` adds discounted_return_mean next to the
    undiscounted return; per decision discounts less than per env step (half as many exponents)."""
    import json

    from laqbl_rl.evaluate import main

    out = {}
    for clock in ("per_step", "per_decision"):
        assert main(["--policy", "scripted:avoid", "--episodes", "20", "--num-envs", "20", "--seed", "3",
                     "--query-failure-prob", "0", "--gamma", "0.9", "--discount", clock, "--json"]) == 0
        out[clock] = json.loads(capsys.readouterr().out)
    for clock, r in out.items():
        assert r["gamma"] == 0.9 and r["discount"] == clock
        assert 0 < r["discounted_return_mean"] < r["return_mean"] == 1.0  # avoid always succeeds, r = 1
    assert out["per_step"]["discounted_return_mean"] < out["per_decision"]["discounted_return_mean"]


def test_objective_cli_takes_one_task_on_one_map(capsys):
    """``python -m laqbl_rl.objective --task-sampler grid_subset_<n>@<k> --map-seed M``: the objective of one
    task of a subset on one training map, the same figures as objective_table with those env options."""
    import json

    from laqbl_rl.objective import main

    args = ["--episodes", "12", "--seed", "7", "--discounts", "0.99:per_decision", "--json"]
    assert main([*args, "--task-sampler", "grid_subset_4@1", "--map-seed", "3"]) == 0
    printed = json.loads(capsys.readouterr().out)
    direct = objective_table([(0.99, "per_decision")], 12, seed=7, p_expert=0.5, query_failure_prob=0.0, bonus=0.4,
                             task_sampler="grid_subset_4@1", map_seed=3)
    assert printed == {name: {"return": row["return"], "0.99:per_decision": row[(0.99, "per_decision")]}
                       for name, row in direct.items()}
    other = objective_table([(0.99, "per_decision")], 12, seed=7, p_expert=0.5, query_failure_prob=0.0, bonus=0.4,
                            task_sampler="grid_subset_4@2", map_seed=3)
    assert any(other[n][(0.99, "per_decision")] != direct[n][(0.99, "per_decision")] for n in direct)
    assert main([*args, "--task-sampler", "grid_subset_4@4"]) == 2
    assert "choose 0 .. 3" in capsys.readouterr().err
