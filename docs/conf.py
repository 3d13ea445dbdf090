"""Sphinx configuration of wpt's documentation site (`make docs`, strict: every warning fails).

Sphinx rather than MkDocs: its CLI reference is generated from the argument parsers themselves
(docs/cli_reference.py), the Python API from the docstrings (autodoc), and it is maintained, where
MkDocs 1.x has had no release since 2024 and Material for MkDocs is in maintenance mode. The
pages stay Markdown (MyST), so they read the same on GitHub.
"""

import os
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective

# The API pages read the kernels' Python, as numba compiles it: nothing is compiled to document.
os.environ.setdefault("NUMBA_DISABLE_JIT", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "docs"))  # cli_reference, the CLI reference's directive

import tomllib  # noqa: E402  (the version, from the one place it is written)

project = "wpt"
release = version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
author = "the wpt authors"
copyright = "2026, the wpt authors"
extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    # MathJax served from the site itself (the package bundles MathJax 3): the pages load
    # nothing from outside, and the equations render offline
    "sphinx-mathjax-offline",
    "cli_reference",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "figures/node_modules"]  # Mermaid, for make figures
# $...$ and $$...$$ math, and amsmath environments (align, gather) for the groups of numbered
# equations: each carries the paper's number with \tag{...}
myst_enable_extensions = ["colon_fence", "dollarmath", "amsmath"]
myst_heading_anchors = 4
# "--rate" stays two hyphens (not an en dash), in the pages and in the generated CLI reference
smartquotes = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# no values: the build runs the kernels as Python (NUMBA_DISABLE_JIT=1), which JIT_DISABLED shows
autodoc_default_options = {"members": True, "show-inheritance": False, "no-value": True}
html_theme = "furo"
html_static_path = ["_static"]
html_css_files = ["wpt.css"]  # a wide table's first column stays in view (docs/_static/wpt.css)
html_title = f"wpt {release}"  # the version on every page
# The build runs offline, so there is no intersphinx inventory for the standard library, numpy
# or numba: type hints that name them are left unlinked. Every other unresolved reference fails.
nitpick_ignore_regex = [
    ("py:class", r"(numpy|np|collections\.abc|pathlib|numba|typing)\..*"),
    ("py:class", r"wpt_service\.core\.\w+\.[A-Z]"),  # a module's TypeVar (F, T)
]


#: reST's inline-markup characters, shown as themselves in a docstring's prose
_MARKUP = re.compile(r"([\\*`|_])")
_CODE_SPAN = re.compile(r"`([^`]+)`")


def _prose(line: str) -> str:
    """One docstring line as reST text: `name` becomes code, every other markup character is
    escaped (|x| is a norm, *args a star, a trailing _ is not a link)."""
    out, at = [], 0
    for m in _CODE_SPAN.finditer(line):
        out.append(_MARKUP.sub(r"\\\1", line[at : m.start()]))
        out.append("\\ ``" + m.group(1).strip() + "``\\ ")  # code, whatever is around it
        at = m.end()
    out.append(_MARKUP.sub(r"\\\1", line[at:]))
    return "".join(out)


_ITEM = re.compile(r"^([-*•]|\d+[.)]|[a-z]\))\s")


def _docstring_as_prose(app, what, name, obj, options, lines: list[str]) -> None:
    """The docstrings are plain text, not reStructuredText: each paragraph is shown in the
    page's own type (a line block: nothing in it is parsed as reST), its wrapped lines joined,
    a list item or an indented line on a line of its own, code spans as code, rather than
    parsed as reST or shown as a highlighted code block."""
    if not lines:
        return
    out: list[str] = []
    base: int | None = None  # the paragraph's indentation
    for line in lines:
        text = line.strip()
        if not text:
            if out and out[-1]:
                out.append("")
            base = None
            continue
        indent = len(line) - len(line.lstrip())
        joins = out and out[-1] and base is not None and indent == base and not _ITEM.match(text)
        if joins:
            out[-1] += " " + _prose(text)
        else:
            out.append("| " + "\u00a0" * (4 * indent // 4) + _prose(text))
            base = indent if not _ITEM.match(text) else indent + 2
    lines[:] = [*out, ""]


def _user_members_only(app, what, name, obj, skip, options) -> bool | None:
    """Leave out of the API page what a user does not call: module-level integer constants
    (record offsets and sizes, e.g. FLY_WORK) and JIT_DISABLED (true only in the docs' build,
    which runs the kernels as Python)."""
    if what == "module" and name.isupper() and isinstance(obj, int):
        return True
    return None


class _SettingsTable(SphinxDirective):
    """``wpt-settings``: every configuration key (wpt_service/cli/config.py SETTINGS) as a
    table, from the code itself, so the reference cannot drift from what the files accept."""

    def run(self) -> list:
        from wpt_service.cli.config import SETTINGS

        rows = [
            ".. list-table::",
            "   :header-rows: 1",
            "   :widths: 22 10 12 14 42",
            "",
            "   * - key",
            "     - unit",
            "     - default",
            "     - flag",
            "     - meaning",
        ]
        for st in SETTINGS:
            default = "(none)" if st.default is None else str(st.default).replace("'", "")
            rows += [
                f"   * - ``[{st.section}] {st.name}``",
                f"     - {_prose(st.unit) or '-'}",
                f"     - ``{default}``" if default else '     - ``""``',
                f"     - ``{st.flag}``" if st.flag else "     - -",
                f"     - {_prose(st.meaning)}",
            ]
        node = nodes.section()
        node.document = self.state.document
        self.state.nested_parse(StringList(rows, source="SETTINGS"), self.content_offset, node)
        return node.children


def setup(app) -> None:
    app.add_directive("wpt-settings", _SettingsTable)
    app.connect("autodoc-process-docstring", _docstring_as_prose)
    app.connect("autodoc-skip-member", _user_members_only)
