"""The shape of the ``vrs`` command: one module per command, defaults read from the library."""

import argparse
import importlib
import pkgutil

import pytest

import vrs_symbolic.cli as cli
from vrs_symbolic.cli.defaults import OPTIONS, LibraryArgument, argument_flags, defaults_for, library_default

NOT_COMMANDS = {"defaults", "outputs", "__main__"}  # modules of the cli package that are not a command
COMMAND_MODULES = sorted(m.name for m in pkgutil.iter_modules(cli.__path__) if m.name not in NOT_COMMANDS)


def _parser(command: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"vrs {command}")
    importlib.import_module(cli.COMMANDS[command][0]).add_arguments(parser)
    return parser


def _action(parser: argparse.ArgumentParser, flag: str) -> argparse.Action:
    for action in parser._actions:
        if flag in action.option_strings:
            return action
    raise AssertionError(f"{parser.prog} has no option {flag}")


@pytest.mark.parametrize("name", COMMAND_MODULES)
def test_every_command_module_has_add_arguments_and_run(name):
    module = importlib.import_module(f"vrs_symbolic.cli.{name}")
    assert callable(module.add_arguments) and callable(module.run)
    assert cli.COMMANDS[name][0] == module.__name__  # and `vrs` dispatches to it


def test_every_command_is_in_the_table():
    assert set(OPTIONS) == set(cli.COMMANDS)
    assert set(COMMAND_MODULES) == set(cli.COMMANDS)


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_help_exits_0(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    assert f"usage: vrs {command}" in capsys.readouterr().out


def _flags(parser: argparse.ArgumentParser) -> set[str]:
    """The parser's options, --help aside."""
    return {flag for action in parser._actions for flag in action.option_strings} - {"-h", "--help"}


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_defaults_equal_the_library_defaults(command):
    parser = _parser(command)
    # an empty table (vrs list) is checked too: then the command has no option to link
    assert OPTIONS[command] or not _flags(parser), (command, sorted(_flags(parser)))
    assert {e.flag for e in OPTIONS[command]} <= _flags(parser)
    for entry in OPTIONS[command]:
        action = _action(parser, entry.flag)
        assert action.dest == entry.dest
        if entry.negated:  # a --no-... switch stands for the library's True
            assert action.default is False and library_default(entry) is True, entry
        elif entry.shares_default:
            expected = library_default(entry)
            assert action.default == expected and type(action.default) is type(expected), (entry, action.default)


@pytest.mark.parametrize("command", sorted(OPTIONS))
def test_the_table_is_unambiguous(command):
    flags = [e.flag for e in OPTIONS[command]]
    arguments = [e.argument for e in OPTIONS[command]]
    assert len(set(flags)) == len(flags)
    assert len(set(arguments)) == len(arguments)  # each library argument names one option in errors
    assert set(defaults_for(command)) <= set(flags)
    if not flags:  # vrs list: nothing to be ambiguous about, and no defaults either
        assert defaults_for(command) == {} and not _flags(_parser(command)), command


def test_library_default_reads_functions_and_dataclasses():
    from vrs_symbolic.tune.objective import ObjectiveSpec

    assert library_default(LibraryArgument("--settle", "vrs_symbolic.tune.objective:ObjectiveSpec", "settle_s")) \
        == ObjectiveSpec().settle_s
    assert library_default(LibraryArgument("--scale", "vrs_symbolic.paths:Path.from_csv", "scale")) == 1.0
    with pytest.raises(ValueError, match="argument: .*'nope'"):
        library_default(LibraryArgument("--x", "vrs_symbolic.tune.objective:ObjectiveSpec", "nope"))
    with pytest.raises(ValueError, match="argument: .*scenarios"):
        library_default(LibraryArgument("--scenario", "vrs_symbolic.tune.tuner:prepare_tuning", "scenarios"))


def test_library_errors_are_shown_with_the_option(capsys):
    assert argument_flags("tune")["speed_quantile"] == "--speed-quantile"
    # the library names its argument (speed_quantile); the command line names the option
    assert cli.main(["tune", "--scenario", "fig9", "--speed-quantile", "2"]) == 2
    reason = capsys.readouterr().err.strip().splitlines()[-1]  # after the "preparing" line
    assert reason == "vrs tune: error: --speed-quantile: expected a number in (0, 1], got 2.0"
    assert cli.main(["landscape", "--scenario", "fig10", "--points", "1", "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == "vrs landscape: error: --points: expected an integer >= 2, got 1"


def test_an_option_not_given_is_not_named():
    from vrs_symbolic.cli import _reason

    error = ValueError("gains: no gain file 'nope'; known gain sets: paper")
    # the scenario's own gain set, not --gains, may be what failed
    assert _reason(error, "simulate", ["simulate", "fig6"]).startswith("gains: no gain file 'nope'")
    assert _reason(error, "simulate", ["simulate", "fig6", "--gains", "nope"]).startswith("--gains: no gain file")
    assert _reason(error, "simulate", ["simulate", "fig6", "--gains=nope"]).startswith("--gains: no gain file")
