"""A Sphinx directive that writes the ``granflow`` command's help, one section per (sub)command.

``.. granflow-cli::`` walks the parser that ``granflow.cli.build_parser`` returns, subcommands of
subcommands included, and puts each one's ``--help`` text in a literal block, so the reference page
cannot drift from the command. Nothing is run but argparse's help formatter.
"""

import argparse
import os

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

WIDTH = "100"  # argparse wraps help at $COLUMNS; fixed here so the page does not depend on the terminal


def walk(parser):
    """(prog, parser) for the parser and every subcommand below it, depth first, in definition order."""
    yield parser.prog, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases map to the same parser once
                yield from walk(sub)


class GranflowCli(SphinxDirective):
    has_content = False

    def run(self):
        from granflow.cli import build_parser

        saved = os.environ.get("COLUMNS")
        os.environ["COLUMNS"] = WIDTH
        try:
            commands = [(prog, sub.format_help()) for prog, sub in walk(build_parser())]
        finally:
            if saved is None:
                os.environ.pop("COLUMNS", None)
            else:
                os.environ["COLUMNS"] = saved
        container = nodes.section()
        for prog, text in commands:
            title = f"``{prog}``"
            rst = StringList([title, "-" * len(title), "", ".. code-block:: text", ""], source="granflow --help")
            for line in text.rstrip().splitlines():
                rst.append(f"   {line}" if line.strip() else "", "granflow --help")
            rst.append("", "granflow --help")
            nested_parse_with_titles(self.state, rst, container)
        return container.children


def setup(app):
    app.add_directive("granflow-cli", GranflowCli)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
