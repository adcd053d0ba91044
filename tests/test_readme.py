"""The README stays true: its scenario field listing is the code's defaults, and every command it
shows parses and (the quick ones here, the long ones under `slow`) runs."""

import re
import shlex

import pytest
from conftest import REPO
from pydrake.common.yaml import yaml_dump_typed

from drake_pfl.apps.cli import main, make_parser
from drake_pfl.scenario import Scenario

README = (REPO / "README.md").read_text()


def code_blocks(language):
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def readme_commands():
    commands = []
    for block in code_blocks("sh"):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("drake-pfl "):
                commands.append(shlex.split(line)[1:])
    return commands


COMMANDS = readme_commands()
# Extra arguments that keep a command short (or non-blocking) when the test runs it.
QUICK = {"simulate": [], "linearize": [], "diagram": [], "play": ["--duration", "0.2", "--realtime-rate", "0"]}
SLOW = ("reproduce", "kpis", "campaign")


def test_the_field_listing_is_the_defaults():
    (listing,) = [b for b in code_blocks("yaml") if b.startswith("model:")]
    assert listing.strip() == yaml_dump_typed(Scenario()).strip()


def test_the_readme_shows_every_subcommand():
    subcommands = {c[0] for c in COMMANDS}
    parser_commands = set(make_parser()._subparsers._group_actions[0].choices)
    assert parser_commands <= subcommands, parser_commands - subcommands


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: " ".join(a))
def test_every_command_parses(argv):
    make_parser().parse_args(argv)


def _run(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("runs", "results"):
        assert not (tmp_path / name).exists()
    argv = list(argv)
    if argv[0] == "simulate" and "--duration" in argv:
        argv[argv.index("--duration") + 1] = "0.2"
    if argv[0] == "campaign":
        argv[1] = str(REPO / argv[1])
        if "--runs" in argv:
            argv[argv.index("--runs") + 1] = "2"
        else:
            argv += ["--runs", "2"]
    return main(argv + QUICK.get(argv[0], []))


@pytest.mark.parametrize("argv", [c for c in COMMANDS if c[0] in QUICK], ids=lambda a: " ".join(a))
def test_quick_commands_run(argv, tmp_path, monkeypatch):
    assert _run(argv, tmp_path, monkeypatch) == 0


@pytest.mark.slow
@pytest.mark.parametrize("argv", [c for c in COMMANDS if c[0] in SLOW], ids=lambda a: " ".join(a))
def test_long_commands_run(argv, tmp_path, monkeypatch):
    if "--scheduler" not in argv:
        assert _run(argv, tmp_path, monkeypatch) == 0
        return
    # The README's Dask example: its scheduler and workers on loopback, as the README starts them
    # (a port of the system's choosing instead of 8786, which may be taken).
    distributed = pytest.importorskip("dask.distributed")
    argv = list(argv)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        argv[argv.index("--scheduler") + 1] = cluster.scheduler_address
        assert _run(argv, tmp_path, monkeypatch) == 0
