"""scripts/_diagnostic_cli.py: the checkpoint diagnostics' shared options, and their checks at the door."""

import pytest
from _scripts import load_script


@pytest.fixture(scope="module")
def cli():
    return load_script("_diagnostic_cli")


def test_defaults_are_the_diagnostics_protocol(cli):
    args = cli.parse_diagnostic_args(cli.diagnostic_parser("d"), ["a.pt", "b.pt"])
    assert args.checkpoints == ["a.pt", "b.pt"]
    assert (args.episodes, args.seed, args.p_expert, args.num_envs) == (500, 10000, 1.0, 16)
    one = cli.parse_diagnostic_args(cli.diagnostic_parser("d", many_checkpoints=False),
                                    ["--checkpoint", "c.pt", "--p-expert", "0"])
    assert one.checkpoint == "c.pt" and one.p_expert == 0.0


@pytest.mark.parametrize("argv, message", [
    (["c.pt", "--episodes", "0"], "--episodes and --num-envs must be >= 1"),
    (["c.pt", "--num-envs", "0"], "--episodes and --num-envs must be >= 1"),
    (["c.pt", "--p-expert", "1.5"], "--p-expert is a probability in [0, 1], got 1.5"),
])
def test_bad_values_exit_2_naming_the_option(cli, argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        cli.parse_diagnostic_args(cli.diagnostic_parser("d"), argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err
