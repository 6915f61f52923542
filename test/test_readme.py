"""The documentation states the code's current interface: docs/parameters.md carries the
declared parameter tables, and the README the two commands and a link to those tables."""

from pathlib import Path

from rover_control.tools.docs import END, params_table, readme_table, START

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / 'README.md').read_text()
PARAMETERS = (ROOT / 'docs' / 'parameters.md').read_text()


def test_parameter_tables_match_the_declared_parameters():
    for block in params_table().split('#### ')[1:]:
        block = '#### ' + block.strip()
        assert block in PARAMETERS, ('docs/parameters.md out of date; regenerate with '
                                     '`python -m rover_control.tools.docs params --write`:\n' +
                                     block)


def test_the_readme_parameter_table_is_the_declared_one():
    block = README.split(START, 1)[1].split(END, 1)[0]
    assert block == '\n' + readme_table(), (
        'README parameter table out of date; regenerate with '
        '`python -m rover_control.tools.docs params --write`')


def test_two_commands_are_documented():
    assert 'make demo' in README and 'make test' in README


def test_readme_links_the_parameter_tables():
    assert '](docs/parameters.md)' in README
