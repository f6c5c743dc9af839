"""argparse as every command of this package uses it: errors on one line, exit code 2."""

from __future__ import annotations

import argparse


def plain(text: str) -> str:
    """A docstring's text for a terminal: without reStructuredText's double backticks and roles."""
    for role in (":func:", ":class:", ":mod:", ":meth:", ":data:"):
        text = text.replace(role, "")
    return text.replace("``", "").replace("`", "")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions kept as written; every option's help ends with its default, unless the help
    already names it or there is none to name (``None``, ``False``, a flag)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            "default" in text.lower()
            or action.default in (None, False, argparse.SUPPRESS)
            or action.option_strings == []
            and action.nargs in ("*", "?", argparse.REMAINDER)
        ):
            return text
        return f"{text} (default: %(default)s)"


class OneLineParser(argparse.ArgumentParser):
    """argparse with errors on one line (``prog: error: message``) and exit code 2, and help
    that shows defaults (:class:`HelpFormatter`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")
