"""The command-line reference (docs/cli.md), generated from the programs' own argument parsers
when the site is built, so that it says what `--help` says and cannot drift from it.

It reads like `git help`: per command its synopsis, its description, its arguments and options
each with its value's name (`--connect URL`) and its help (which gives the default, once), the
argparse groups as groups, the options several commands share written once (each command links
to them), and the command's examples (`Parser.examples`, which tests/test_cli_examples.py runs).

Directive: ``wpt-cli-reference`` (no arguments), for `wpt` and `wpt-sim`.
"""

from __future__ import annotations

import argparse
import re
from collections import Counter
from collections.abc import Iterator

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

_CODE = re.compile(r"`([^`]+)`")

#: Parser holds this for the parsers it builds; a parser without it has no examples
_EXAMPLES = "examples"


def _programs() -> list[tuple[str, argparse.ArgumentParser]]:
    from sim_vehicle.cli import build_parser as sim_parser
    from wpt_service.cli.main import build_parser as wpt_parser

    return [("wpt", wpt_parser()), ("wpt-sim", sim_parser())]


def _subcommands(parser: argparse.ArgumentParser) -> list[argparse._SubParsersAction]:
    return [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]


def _commands(
    path: str, parser: argparse.ArgumentParser
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every command a user runs (`wpt vehicle check`, not `wpt vehicle`), in --help's order."""
    subs = _subcommands(parser)
    if not subs:
        yield path, parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from _commands(f"{path} {name}", sub)


def _helps(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each subcommand's one-line help, by name."""
    out: dict[str, str] = {}
    for action in _subcommands(parser):
        for choice in action._choices_actions:
            out[choice.dest] = choice.help or ""
    return out


def _invocation(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """`-o, --output FILE` or `FILE`: the option's spellings and its value's name."""
    fmt = parser._get_formatter()
    if not action.option_strings:
        return fmt._metavar_formatter(action, action.dest)(1)[0]
    flags = ", ".join(action.option_strings)
    if action.nargs == 0:
        return flags
    return f"{flags} {fmt._format_args(action, fmt._get_default_metavar_for_optional(action))}"


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The option's help as --help prints it (%(default)s and the like filled in)."""
    if not action.help:
        return ""
    return parser._get_formatter()._expand_help(action)


def _key(parser: argparse.ArgumentParser, action: argparse.Action) -> tuple[str, str, bool]:
    """What makes two commands' options the same option: spelling, value, help, required."""
    return _invocation(parser, action), _help(parser, action), bool(action.required)


def _anchor(text: str) -> str:
    return "cli-" + re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _text(text: str) -> list[nodes.Node]:
    """Plain text with its `code spans` as code."""
    out: list[nodes.Node] = []
    at = 0
    for m in _CODE.finditer(text):
        out.append(nodes.Text(text[at : m.start()]))
        out.append(nodes.literal(m.group(1), m.group(1)))
        at = m.end()
    out.append(nodes.Text(text[at:]))
    return out


def _paragraphs(text: str | None) -> list[nodes.Node]:
    """A description as paragraphs (argparse descriptions are one paragraph, or several
    separated by blank lines)."""
    if not text:
        return []
    parts = [" ".join(p.split()) for p in re.split(r"\n\s*\n", text.strip())]
    return [nodes.paragraph("", "", *_text(p)) for p in parts if p]


def _section(title: str, anchor: str, *, code: bool = True) -> nodes.section:
    sec = nodes.section(ids=[anchor], names=[anchor])
    sec += nodes.title("", "", nodes.literal(title, title) if code else nodes.Text(title))
    return sec


def _usage(parser: argparse.ArgumentParser) -> nodes.literal_block:
    prefix = "usage: "  # argparse's, and the indentation of its continuation lines
    lines = parser.format_usage().removeprefix(prefix).rstrip().splitlines()
    text = "\n".join([lines[0], *(line.removeprefix(" " * len(prefix)) for line in lines[1:])])
    block = nodes.literal_block(text, text, language="text")
    block["classes"].append("cli-synopsis")
    return block


def _options(
    parser: argparse.ArgumentParser, actions: list[argparse.Action]
) -> nodes.definition_list:
    dl = nodes.definition_list(classes=["cli-options"])
    for action in actions:
        term = nodes.term(
            "", "", nodes.literal(_invocation(parser, action), _invocation(parser, action))
        )
        body = _help(parser, action)
        if action.required and action.option_strings:
            body = f"Required. {body}"
        if action.choices is not None and action.metavar is not None:
            body = f"{body} (one of: {', '.join(map(str, action.choices))})"
        item = nodes.definition_list_item(
            "", term, nodes.definition("", nodes.paragraph("", "", *_text(body)))
        )
        dl += item
    return dl


def _groups(
    parser: argparse.ArgumentParser,
) -> list[tuple[str | None, str | None, list[argparse.Action]]]:
    """The parser's argument groups with what the user sets in them (no -h, no subcommands):
    argparse's own two (positional arguments, options) untitled here, the others as titled."""
    out = []
    for group in parser._action_groups:
        actions = [
            a
            for a in group._group_actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
            and a.help != argparse.SUPPRESS
        ]
        if not actions:
            continue
        own = group in (parser._positionals, parser._optionals)
        out.append((None if own else group.title, None if own else group.description, actions))
    return out


def all_commands() -> list[tuple[str, argparse.ArgumentParser]]:
    """Every command of both programs, as the page lists them."""
    return [(path, p) for prog, parser in _programs() for path, p in _commands(prog, parser)]


def shared_options(commands: list[tuple[str, argparse.ArgumentParser]]) -> dict[tuple, str]:
    """The options two or more commands take alike (`_key`), each with its own anchor."""
    uses = Counter(
        _key(p, a)
        for _, p in commands
        for _, _, actions in _groups(p)
        for a in actions
        if a.option_strings
    )
    shared: dict[tuple, str] = {}
    for key, n in uses.items():
        if n >= 2:
            base = _anchor("shared " + key[0].split()[0].split(",")[-1])
            anchor, k = base, 2
            while anchor in shared.values():
                anchor, k = f"{base}-{k}", k + 1
            shared[key] = anchor
    return shared


class CliReference(SphinxDirective):
    """``wpt-cli-reference``: both programs, every command, the shared options once."""

    def run(self) -> list[nodes.Node]:
        programs = _programs()
        commands = all_commands()
        shared = shared_options(commands)
        users: dict[tuple, list[str]] = {}  # filled as the commands are written
        out: list[nodes.Node] = []
        for prog, parser in programs:
            out.append(self._program(prog, parser, shared, users))
        out.append(self._shared(commands, shared, users))
        self._label(out)
        return out

    def _label(self, found: list[nodes.Node]) -> None:
        """Every section a target other pages can link to (`cli.md#cli-wpt-run`, or
        {ref}`cli-wpt-run`), as a heading of the page's own would be."""
        std = self.env.get_domain("std")
        for top in found:
            for sec in top.findall(nodes.section):
                anchor, title = sec["ids"][0], sec[0].astext()
                std.anonlabels[anchor] = (self.env.docname, anchor)
                std.labels[anchor] = (self.env.docname, anchor, title)

    def _program(
        self, prog: str, parser: argparse.ArgumentParser, shared: dict, users: dict
    ) -> nodes.section:
        sec = _section(prog, _anchor(prog))
        sec += _usage(parser)
        sec += _paragraphs(parser.description)
        helps = _helps(parser)
        if helps:
            table = nodes.definition_list(classes=["cli-commands"])
            for name, sub in _subcommands(parser)[0].choices.items():
                ref = nodes.reference("", "", nodes.literal(f"{prog} {name}", f"{prog} {name}"))
                ref["refid"] = _anchor(f"{prog} {name}")
                leaves = [path for path, _ in _commands(f"{prog} {name}", sub)]
                if leaves != [f"{prog} {name}"]:  # `wpt vehicle`: its commands are the sections
                    ref["refid"] = _anchor(leaves[0])
                term = nodes.term("", "", ref)
                table += nodes.definition_list_item(
                    "", term, nodes.definition("", nodes.paragraph("", "", *_text(helps[name])))
                )
            sec += nodes.rubric("", "Commands")
            sec += table
        sec += _paragraphs(parser.epilog)
        for path, p in _commands(prog, parser):
            sec += self._command(path, p, shared, users, own_section=path != prog)
        return sec

    def _command(
        self,
        path: str,
        parser: argparse.ArgumentParser,
        shared: dict,
        users: dict,
        *,
        own_section: bool,
    ) -> nodes.Element:
        sec: nodes.Element = _section(path, _anchor(path)) if own_section else nodes.container()
        if own_section:
            sec += _usage(parser)
            sec += _paragraphs(parser.description)
        linked: list[argparse.Action] = []
        for title, description, actions in _groups(parser):
            own = [a for a in actions if not a.option_strings or _key(parser, a) not in shared]
            linked += [a for a in actions if a.option_strings and _key(parser, a) in shared]
            if not own:
                continue
            if title is None:
                positional = [a for a in own if not a.option_strings]
                optional = [a for a in own if a.option_strings]
                if positional:
                    sec += nodes.rubric("", "Arguments")
                    sec += _options(parser, positional)
                if optional:
                    sec += nodes.rubric("", "Options")
                    sec += _options(parser, optional)
            else:
                sec += nodes.rubric("", "", *_text(title[0].upper() + title[1:]))
                sec += _paragraphs(description)
                sec += _options(parser, own)
        if linked:
            para = nodes.paragraph("", "Also the shared options ")
            for i, action in enumerate(linked):
                key = _key(parser, action)
                users.setdefault(key, []).append(path)
                ref = nodes.reference("", "", nodes.literal(key[0], key[0]))
                ref["refid"] = shared[key]
                para += [nodes.Text(", " if i else ""), ref]
            para += nodes.Text(".")
            sec += para
        examples = getattr(parser, _EXAMPLES, ())
        if examples:
            sec += nodes.rubric("", "Examples" if len(examples) > 1 else "Example")
            text = "\n".join(examples)
            sec += nodes.literal_block(text, text, language="shell")
        return sec

    def _shared(self, commands: list, shared: dict, users: dict) -> nodes.section:
        """The shared options once, in sets: those the same commands take, under their
        argparse group's title where they have one, else under the commands' names."""
        sec = _section("Shared options", _anchor("shared options"), code=False)
        sec += nodes.paragraph(
            "",
            "Options that several commands take, written once; each command's section links "
            "here. They come in sets, each taken by the same commands.",
        )
        for (title, who), keys in _sets(commands, shared, users).items():
            rubric = nodes.rubric("")
            if title:
                rubric += _text(title[0].upper() + title[1:] + ": ")
            rubric += nodes.Text("taken by ")
            for i, user in enumerate(who):
                ref = nodes.reference("", "", nodes.literal(user, user))
                ref["refid"] = _anchor(user)
                rubric += [nodes.Text(", " if i else ""), ref]
            sec += rubric
            dl = nodes.definition_list(classes=["cli-options"])
            for key in keys:
                term = nodes.term("", "", nodes.literal(key[0], key[0]))
                term["ids"] = [shared[key]]
                body = f"Required. {key[1]}" if key[2] else key[1]
                dl += nodes.definition_list_item(
                    "", term, nodes.definition("", nodes.paragraph("", "", *_text(body)))
                )
            sec += dl
        return sec


def _sets(commands: list, shared: dict, users: dict) -> dict[tuple, list[tuple]]:
    """The shared options by (their argparse group's title, the commands that take them), each
    option once, in the order the commands first show them."""
    sets: dict[tuple, list[tuple]] = {}
    seen: set = set()
    for _path, parser in commands:
        for title, _, actions in _groups(parser):
            for action in actions:
                key = _key(parser, action) if action.option_strings else None
                if key in shared and key not in seen:
                    seen.add(key)
                    sets.setdefault((title, tuple(users[key])), []).append(key)
    return sets


def setup(app) -> dict:
    app.add_directive("wpt-cli-reference", CliReference)
    return {"parallel_read_safe": True}
