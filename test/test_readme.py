"""The README states the code's current interface: its parameter tables are the declared ones."""

from pathlib import Path

from rover_control.docs import params_table

README = (Path(__file__).resolve().parent.parent / 'README.md').read_text()


def test_parameter_tables_match_the_declared_parameters():
    for block in params_table().split('#### ')[1:]:
        block = '#### ' + block.strip()
        assert block in README, ('README parameter table out of date; regenerate with '
                                 '`python -m rover_control.docs params`:\n' + block)


def test_two_commands_are_documented():
    assert 'make demo' in README and 'make test' in README
