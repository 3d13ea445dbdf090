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
import textwrap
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


def _formatter(parser: argparse.ArgumentParser) -> argparse.HelpFormatter:
    """argparse's formatter at 80 columns, whatever the terminal of whoever builds the site."""
    return parser.formatter_class(prog=parser.prog, width=80)


def _invocation(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """`-o, --output FILE`, `FILE` or `[SPEC]`: the option's spellings and its value's name."""
    fmt = _formatter(parser)
    if not action.option_strings:
        return fmt._format_args(action, fmt._get_default_metavar_for_positional(action))
    flags = ", ".join(action.option_strings)
    if action.nargs == 0:
        return flags
    return f"{flags} {fmt._format_args(action, fmt._get_default_metavar_for_optional(action))}"


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The option's help as --help prints it (%(default)s and the like filled in)."""
    if not action.help:
        return ""
    return _formatter(parser)._expand_help(action)


Key = tuple[str, str, bool]


def _key(parser: argparse.ArgumentParser, action: argparse.Action) -> Key:
    """What makes two commands' options the same option: spelling, value, help, required."""
    return _invocation(parser, action), _help(parser, action), bool(action.required)


def _short(key: Key) -> str:
    """A shared option as a link names it: its long spelling and value (`--output FILE`),
    marked when the command requires it."""
    flags, _, value = key[0].rpartition(", ")[2].partition(" ")
    text = f"{flags} {value}".strip()
    return f"{text} (required)" if key[2] else text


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
    fmt = _formatter(parser)
    fmt.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups, prefix="")
    text = textwrap.dedent(fmt.format_help()).strip()
    block = nodes.literal_block(text, text, language="text")
    block["classes"].append("cli-synopsis")
    return block


def _body(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    body = _help(parser, action)
    if action.required and action.option_strings:
        body = f"Required. {body}"
    if action.choices is not None and action.metavar is not None:
        body = f"{body} (one of: {', '.join(map(str, action.choices))})"
    return body


def _item(
    parser: argparse.ArgumentParser, action: argparse.Action, anchor: str | None = None
) -> nodes.definition_list_item:
    shown = _invocation(parser, action)
    term = nodes.term("", "", nodes.literal(shown, shown))
    if anchor:
        term["ids"] = [anchor]
    body = nodes.paragraph("", "", *_text(_body(parser, action)))
    return nodes.definition_list_item("", term, nodes.definition("", body))


def _options(
    parser: argparse.ArgumentParser, actions: list[argparse.Action]
) -> nodes.definition_list:
    dl = nodes.definition_list(classes=["cli-options"])
    for action in actions:
        dl += _item(parser, action)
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


def shared_options(commands: list[tuple[str, argparse.ArgumentParser]]) -> dict[Key, str]:
    """The options two or more commands take alike (`_key`), each with its own anchor."""
    uses = Counter(_key(p, a) for _, p in commands for a in _settable(p) if a.option_strings)
    shared: dict[Key, str] = {}
    for key, n in uses.items():
        if n >= 2:
            base = _anchor("shared " + _short(key).split()[0])
            anchor, k = base, 2
            while anchor in shared.values():
                anchor, k = f"{base}-{k}", k + 1
            shared[key] = anchor
    return shared


def users_of(commands: list[tuple[str, argparse.ArgumentParser]], shared: dict) -> dict:
    """Each shared option's commands, in the page's order."""
    users: dict[Key, list[str]] = {key: [] for key in shared}
    for path, parser in commands:
        for action in _settable(parser):
            key = _key(parser, action) if action.option_strings else None
            if key in users:
                users[key].append(path)
    return users


def _settable(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for _, _, actions in _groups(parser) for a in actions]


class CliReference(SphinxDirective):
    """``wpt-cli-reference``: both programs, every command, the shared options once."""

    def run(self) -> list[nodes.Node]:
        commands = all_commands()
        self.shared = shared_options(commands)
        self.users = users_of(commands, self.shared)
        out: list[nodes.Node] = [self._command(prog, parser) for prog, parser in _programs()]
        out.append(self._shared(commands))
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

    def _table(self, path: str, parser: argparse.ArgumentParser) -> list[nodes.Node]:
        """The commands under `path`, each linked to its section, with its one line."""
        helps = _helps(parser)
        table = nodes.definition_list(classes=["cli-commands"])
        for name in _subcommands(parser)[0].choices:
            ref = nodes.reference("", "", nodes.literal(f"{path} {name}", f"{path} {name}"))
            ref["refid"] = _anchor(f"{path} {name}")
            text = nodes.paragraph("", "", *_text(helps.get(name, "")))
            table += nodes.definition_list_item(
                "", nodes.term("", "", ref), nodes.definition("", text)
            )
        return [nodes.rubric("", "Commands"), table]

    def _command(self, path: str, parser: argparse.ArgumentParser) -> nodes.section:
        """A command's section (a program's too: `wpt`, whose own option is --version, and
        `wpt-sim`); one with commands of its own (`wpt`, `wpt keys`) holds theirs."""
        sec = _section(path, _anchor(path))
        sec += _usage(parser)
        sec += _paragraphs(parser.description)
        if _subcommands(parser):
            sec += self._table(path, parser)
        sec += self._arguments(path, parser)
        sec += _paragraphs(parser.epilog)
        sec += self._examples(parser)
        for action in _subcommands(parser):
            for name, sub in action.choices.items():
                sec += self._command(f"{path} {name}", sub)
        return sec

    def _arguments(self, path: str, parser: argparse.ArgumentParser) -> list[nodes.Node]:
        """Its arguments and options by group: its own written out, the shared ones linked."""
        out: list[nodes.Node] = []
        for title, description, actions in _groups(parser):
            own = [a for a in actions if not a.option_strings or _key(parser, a) not in self.shared]
            linked = [_key(parser, a) for a in actions if a not in own]
            if title is None:
                positional = [a for a in own if not a.option_strings]
                if positional:
                    out += [nodes.rubric("", "Arguments"), _options(parser, positional)]
                own = [a for a in own if a.option_strings]
                if own or linked:
                    out.append(nodes.rubric("", "Options"))
            else:
                out.append(nodes.rubric("", "", *_text(title[0].upper() + title[1:])))
                out += _paragraphs(description)
            if own:
                out.append(_options(parser, own))
            if linked:
                out.append(self._links(linked))
        return out

    def _links(self, keys: list[Key]) -> nodes.paragraph:
        para = nodes.paragraph("", "Shared with other commands: ")
        for i, key in enumerate(keys):
            ref = nodes.reference("", "", nodes.literal(_short(key), _short(key)))
            ref["refid"] = self.shared[key]
            para += [nodes.Text("; " if i else ""), ref]
        para += nodes.Text(".")
        return para

    @staticmethod
    def _examples(parser: argparse.ArgumentParser) -> list[nodes.Node]:
        examples = getattr(parser, _EXAMPLES, ())
        if not examples:
            return []
        text = "\n".join(examples)
        rubric = nodes.rubric("", "Examples" if len(examples) > 1 else "Example")
        return [rubric, nodes.literal_block(text, text, language="shell")]

    def _shared(self, commands: list) -> nodes.section:
        """The shared options once, in sets: those the same commands take, under their
        argparse group's title where they have one, else under the commands' names."""
        sec = _section("Shared options", _anchor("shared options"), code=False)
        sec += nodes.paragraph(
            "",
            "Options that several commands take, written once; each command's section links "
            "here. They come in sets, each taken by the same commands.",
        )
        for (title, who), options in _sets(commands, self.shared, self.users).items():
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
            for parser, action in options:
                dl += _item(parser, action, self.shared[_key(parser, action)])
            sec += dl
        return sec


def _sets(commands: list, shared: dict, users: dict) -> dict[tuple, list[tuple]]:
    """The shared options, as (parser, action) of their first use, by (their argparse group's
    title, the commands that take them); each option once, in the order the page shows them."""
    sets: dict[tuple, list[tuple]] = {}
    seen: set = set()
    for _path, parser in commands:
        for title, _, actions in _groups(parser):
            for action in actions:
                key = _key(parser, action) if action.option_strings else None
                if key in shared and key not in seen:
                    seen.add(key)
                    sets.setdefault((title, tuple(users[key])), []).append((parser, action))
    return sets


def setup(app) -> dict:
    app.add_directive("wpt-cli-reference", CliReference)
    return {"parallel_read_safe": True}
