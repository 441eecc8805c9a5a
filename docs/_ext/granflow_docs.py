"""Two Sphinx directives that keep pages in step with the code they describe.

``.. granflow-cli::`` walks the parser that ``granflow.cli.build_parser`` returns, subcommands of
subcommands included, and puts each one's ``--help`` text in a literal block. Nothing is run but
argparse's help formatter.

``.. granflow-example:: NAME.py`` shows an example script of docs/examples: the paragraphs of its
docstring after the first line as text, then the code that follows the docstring. The script is read,
never run (the test suite runs it).
"""

import argparse
import ast
import os
import pathlib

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


class GranflowExample(SphinxDirective):
    required_arguments = 1
    has_content = False

    def run(self):
        rel, path = self.env.relfn2path(self.arguments[0])
        self.env.note_dependency(rel)
        source = pathlib.Path(path).read_text()
        tree = ast.parse(source)
        doc = ast.get_docstring(tree)
        if doc is None:
            raise self.error(f"{self.arguments[0]} has no docstring to describe it")
        end = tree.body[0].end_lineno  # the docstring is the first statement
        code = "\n".join(source.splitlines()[end:]).strip("\n")
        text = doc.split("\n\n", 1)[1] if "\n\n" in doc else ""
        rst = StringList(source=path)
        for line in text.splitlines() + ["", ".. code-block:: python", ""]:
            rst.append(line, path)
        for line in code.splitlines():
            rst.append(f"   {line}" if line.strip() else "", path)
        container = nodes.container()
        self.state.nested_parse(rst, self.content_offset, container)
        return container.children


def setup(app):
    app.add_directive("granflow-cli", GranflowCli)
    app.add_directive("granflow-example", GranflowExample)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
