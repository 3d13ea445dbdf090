"""Check the built site (`make docs` runs it on out/docs): it fails, naming the page and what
is wrong, when a page

- loads anything from outside the site (a script, stylesheet, image, font, frame or media
  whose address has a scheme or starts with //): the site must read offline, equations
  included (MathJax is served from _static/mathjax);
- shows math as raw TeX: a `$...$` or `$$` left in the text, or `\\(`, `\\[` outside the
  elements MathJax typesets (the source's math was not parsed);
- shows an entity escaped twice (`&#x27;` read as text: "vehicle&#x27;s"), in a page or in the
  search index's titles (search results show them as written), or raw TeX in a page title
  there (a heading's math is indexed as its TeX source: write headings in words).

Links to other sites (<a href>) are navigation, not loads, and are allowed. Text inside code,
pre, kbd and samp is code, and inside an element of class `math` it is what MathJax
typesets: neither is judged. Run: python docs/check_site.py out/docs
"""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path

#: attributes through which a page loads something, by element
LOADS = {
    "script": ("src",),
    "img": ("src", "srcset"),
    "iframe": ("src",),
    "audio": ("src",),
    "video": ("src", "poster"),
    "source": ("src", "srcset"),
    "embed": ("src",),
    "object": ("data",),
    "link": ("href",),  # only rel=stylesheet/preload/icon/... : see _loading_link
}
LOADING_RELS = {"stylesheet", "preload", "prefetch", "icon", "modulepreload", "manifest"}
CODE = {"code", "pre", "kbd", "samp", "script", "style"}
RAW_MATH = re.compile(r"[\^_]\{|\$\$|(?<![\w$])\$[^$\s][^$]*\$(?![\w$])|\\\(|\\\[")
DOUBLE_ESCAPED = re.compile(r"&#x?[0-9a-fA-F]+;|&(amp|lt|gt|quot|apos);")
EXTERNAL = re.compile(r"^(?:[a-zA-Z][a-zA-Z0-9+.-]*:|//)")


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.problems: list[str] = []
        self._skip: list[str] = []  # open code or math elements

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        for name in LOADS.get(tag, ()):
            if tag == "link" and not (set(a.get("rel", "").split()) & LOADING_RELS):
                continue
            for url in a.get(name, "").split(","):
                url = url.strip().split(" ")[0]
                if url and EXTERNAL.match(url) and not url.startswith("data:"):
                    self.problems.append(f"loads from outside: <{tag} {name}={url!r}>")
        if tag in CODE or "math" in a.get("class", "").split():
            self._skip.append(tag)

    def handle_endtag(self, tag: str) -> None:
        if self._skip and self._skip[-1] == tag:
            self._skip.pop()

    def handle_data(self, data: str) -> None:
        if self._skip:
            return
        if m := RAW_MATH.search(data):
            self.problems.append(
                f"raw TeX in the text: {data[max(0, m.start() - 30) : m.end() + 30]!r}"
            )
        if m := DOUBLE_ESCAPED.search(data):
            self.problems.append(
                f"an entity escaped twice: {data[max(0, m.start() - 30) : m.end() + 30]!r}"
            )


def _index_titles(text: str) -> list[str]:
    """The page and section titles of Sphinx's searchindex.js (`Search.setIndex({...})`)."""
    import json

    start = text.find("(")
    try:
        index = json.loads(text[start + 1 : text.rfind(")")])
    except ValueError:
        return []
    return [*index.get("titles", []), *index.get("alltitles", {})]


def check_site(site: Path) -> list[str]:
    """Every problem of every page under `site`, as 'PAGE: problem'."""
    found = []
    for page in sorted(site.rglob("*.html")):
        if "_static" in page.parts or "_sources" in page.parts:
            continue
        parser = _Page()
        parser.feed(page.read_text(encoding="utf-8"))
        found += [f"{page.relative_to(site)}: {p}" for p in parser.problems]
    index = site / "searchindex.js"  # the titles and terms the search shows as text
    if index.exists():
        text = index.read_text(encoding="utf-8")
        for m in DOUBLE_ESCAPED.finditer(text):
            found.append(
                f"searchindex.js: an entity escaped twice, shown raw in search results: "
                f"{text[max(0, m.start() - 30) : m.end() + 10]!r}"
            )
            break
        for title in _index_titles(text):  # as the search results show them
            if re.search(r"\\[a-zA-Z]+|\$", title):
                found.append(f"searchindex.js: raw TeX in a title the search shows: {title!r}")
    return found


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print("usage: python docs/check_site.py SITE_DIR (the built site, e.g. out/docs)")
        return 2
    problems = check_site(Path(argv[0]))
    for p in problems:
        print(f"docs/check_site.py: {p}")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
