"""Study commands: how a study plugs into ``rehab-cosim`` without the CLI knowing it.

A study (or any command built on the toolchain: a gain check, a report) is a
:class:`Command`: it names itself, declares its options, turns them into its typed config,
runs, and prints a summary. It registers under an entry point of the installed package::

    [project.entry-points."rehab_cosim.studies"]      # rehab-cosim study NAME
    exo-nilc = "studies.exo_nilc_command:COMMAND"

    [project.entry-points."rehab_cosim.commands"]     # rehab-cosim NAME
    check-gains = "studies.theorem1_command:COMMAND"

so ``cosim.cli`` finds it through :func:`registered` and never imports ``studies``; a user's
own package registers its studies the same way. Option defaults come from the study's config
class (one place), not from the CLI.

Example (a study of one's own, in ``mypackage/mystudy.py``)::

    class MyStudy(Command):
        name, help = "my-study", "what it does"

        def add_arguments(self, parser):
            parser.add_argument("--gain", type=float, default=MyConfig().gain)

        def config_from_args(self, args):
            return MyConfig(gain=args.gain)

        def run(self, config, args):
            return run_my_study(config)          # a JSON-ready summary

        def print_summary(self, summary, args):
            print(summary["verdict"])
            return 0

    COMMAND = MyStudy()
"""

from __future__ import annotations

import argparse
from importlib.metadata import entry_points

from .errors import UsageError

__all__ = ["Command", "registered", "GROUPS"]

GROUPS = {"study": "rehab_cosim.studies", "command": "rehab_cosim.commands"}
"""Entry-point groups: ``study`` commands run as ``rehab-cosim study NAME``, ``command`` ones
as ``rehab-cosim NAME``."""


class Command:
    """A command the CLI runs: subclass, set ``name``, ``help`` (and ``description``)."""

    name: str = ""
    help: str = ""
    description: str = ""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Declare the options (their defaults from the config class)."""

    def config_from_args(self, args: argparse.Namespace):
        """The typed config of a run from the parsed options. A ValueError here (a config
        class refusing a value) is the user's input: the CLI prints it, exit status 2."""
        return None

    def run(self, config, args: argparse.Namespace) -> dict:
        """Run; return the summary (what :meth:`print_summary` shows)."""
        raise NotImplementedError

    def print_summary(self, summary: dict, args: argparse.Namespace) -> int:
        """Print what a user reads at the end; return the exit status."""
        return 0

    def main(self, args: argparse.Namespace) -> int:
        try:
            config = self.config_from_args(args)
        except UsageError:
            raise
        except ValueError as exc:
            raise UsageError(f"{self.name}: {exc}") from None
        return self.print_summary(self.run(config, args), args)


def registered(kind: str) -> list[Command]:
    """The commands installed under ``kind`` ("study" or "command"), by name."""
    commands = []
    for point in sorted(entry_points(group=GROUPS[kind]), key=lambda p: p.name):
        command = point.load()
        if not isinstance(command, Command):
            raise TypeError(f"entry point {point.name} = {point.value} is a "
                            f"{type(command).__name__}, not a cosim.study.Command")
        commands.append(command)
    return commands
