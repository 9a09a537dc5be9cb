"""Sphinx directive ``cli-reference``: the command-line reference, from the parser itself.

It walks :func:`smcde.cli.main._parser` (the parser ``smcde`` runs) and writes, for the
program and for each subcommand in order, a section with its one-line help, its usage
line and every argument (option strings, metavar, choices, whether required, which
options exclude each other, the help text). Nothing is written by hand, so the page
cannot drift from the parser: a new option or command appears on the next build.
"""

from __future__ import annotations

import argparse

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

__all__ = ["CliReference", "setup"]


def _parser() -> argparse.ArgumentParser:
    from smcde.cli.main import _parser as build  # the one place the CLI is defined

    return build()


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, one-line help, parser) of every subcommand, in the parser's order."""
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
            for name, sub in action.choices.items():
                found.append((name, helps.get(name, ""), sub))
    return found


def _expanded_help(action: argparse.Action, prog: str) -> str:
    """The help text with argparse's ``%(default)s``-style fields filled in."""
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    params = dict(vars(action), prog=prog)
    if params.get("choices") is not None:
        params["choices"] = ", ".join(str(c) for c in params["choices"])
    try:
        return action.help % params
    except (KeyError, TypeError, ValueError):
        return action.help


def _exclusive_partners(parser: argparse.ArgumentParser) -> dict[int, list[str]]:
    partners: dict[int, list[str]] = {}
    for group in parser._mutually_exclusive_groups:
        for action in group._group_actions:
            partners[id(action)] = [o.option_strings[0] for o in group._group_actions
                                    if o is not action and o.option_strings]
    return partners


def _fixed_width(prog: str) -> argparse.HelpFormatter:
    return argparse.HelpFormatter(prog, width=88)


def _invocation(action: argparse.Action) -> str:
    if not action.option_strings:
        return action.metavar or action.dest
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    metavar = action.metavar or action.dest.upper()
    return ", ".join(f"{o} {metavar}" for o in action.option_strings)


class CliReference(SphinxDirective):
    """``.. cli-reference::``: one section per command of ``smcde``."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        parser = _parser()
        out: list[nodes.Node] = [self._section(parser.prog, parser.description or "", parser,
                                               top=True)]
        for name, summary, sub in _subcommands(parser):
            out.append(self._section(f"{parser.prog} {name}", summary, sub))
        return out

    def _section(self, title: str, summary: str, parser: argparse.ArgumentParser, *,
                 top: bool = False) -> nodes.section:
        section = nodes.section(ids=[nodes.make_id(title)],
                                names=[nodes.fully_normalize_name(title)])
        section += nodes.title(text=title)
        if summary:
            text = summary[0].upper() + summary[1:]
            section += nodes.paragraph(text=text if text.endswith((".", "?", "!")) else text + ".")
        parser.formatter_class = _fixed_width  # the same usage lines on any terminal
        usage = parser.format_usage().strip()
        section += nodes.literal_block(usage, usage, language="text")
        partners = _exclusive_partners(parser)
        rows = []
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            rows.append(self._item(action, parser.prog, partners.get(id(action), [])))
        if top:
            rows.append(self._item_text("COMMAND", "one of the commands below"))
        if rows:
            items = nodes.definition_list()
            items.extend(rows)
            section += items
        self.state.document.note_implicit_target(section)
        return section

    def _item(self, action: argparse.Action, prog: str,
              partners: list[str]) -> nodes.definition_list_item:
        text = _expanded_help(action, prog)
        notes = []
        if action.choices is not None:
            notes.append("one of " + ", ".join(str(c) for c in action.choices))
        if action.required and action.option_strings:
            notes.append("required")
        if isinstance(action, argparse._AppendAction):
            notes.append("repeatable")
        if partners:
            notes.append("not with " + ", ".join(partners))
        if notes:
            text = f"{text} ({'; '.join(notes)})" if text else "; ".join(notes)
        return self._item_text(_invocation(action), text)

    @staticmethod
    def _item_text(term: str, text: str) -> nodes.definition_list_item:
        item = nodes.definition_list_item()
        item += nodes.term("", "", nodes.literal(term, term))
        definition = nodes.definition()
        definition += nodes.paragraph(text=text)
        item += definition
        return item


def setup(app):
    app.add_directive("cli-reference", CliReference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
