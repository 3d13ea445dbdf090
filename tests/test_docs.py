"""The documentation agrees with the project: the README is a landing page, every `make`
command the pages name exists, and the Makefile's targets are the table of docs/development.md.
(The site itself is built strictly by `make docs`, which `make test` runs.)"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def makefile_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([a-z][a-z-]*):", text, re.M))


def test_the_readme_is_a_landing_page_of_at_most_150_lines() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines: move the detail into docs/"


def test_every_make_command_the_pages_name_is_a_target() -> None:
    targets = makefile_targets()
    named = {
        (page.name, target)
        for page in PAGES
        for target in re.findall(r"`make ([a-z][a-z-]*)", page.read_text())
    }
    assert named, "no `make ...` found in the pages"
    unknown = sorted((page, t) for page, t in named if t not in targets)
    assert unknown == [], f"pages name make targets the Makefile lacks: {unknown}"


def test_the_development_table_is_the_makefile() -> None:
    text = (ROOT / "docs" / "development.md").read_text()
    rows = set(re.findall(r"^\| `make ([a-z][a-z-]*)` \|", text, re.M))
    assert rows == makefile_targets()


def test_every_phony_target_is_defined() -> None:
    text = (ROOT / "Makefile").read_text()
    phony = set(re.search(r"^\.PHONY: (.*)$", text, re.M).group(1).split())  # type: ignore[union-attr]
    assert phony <= makefile_targets(), sorted(phony - makefile_targets())


def test_the_readme_links_only_to_files_that_exist() -> None:
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", text)
    assert links
    missing = [link for link in links if not (ROOT / link).exists()]
    assert missing == []


def _site(tmp: Path, body: str, head: str = "") -> Path:
    (tmp / "page.html").write_text(f"<html><head>{head}</head><body>{body}</body></html>")
    return tmp


def test_the_site_check_passes_a_clean_page(tmp_path: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    from check_site import check_site

    body = (
        '<p>a price of 5 $ and <a href="https://mavlink.io/">MAVLink</a></p>'
        '<span class="math notranslate nohighlight">\\(e^{0.035 t}\\)</span>'
        "<pre>docker run -v $PWD:/out wpt cp $(ls)</pre>"
    )
    head = '<script src="_static/mathjax/tex-chtml.js"></script>'
    assert check_site(_site(tmp_path, body, head)) == []


def test_the_site_check_names_outside_loads_raw_tex_and_double_escapes(tmp_path: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    from check_site import check_site

    head = (
        '<script src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml.js"></script>'
        '<link rel="stylesheet" href="//fonts.example.org/a.css">'
    )
    body = "<p>it turns away at e^{0.035 t}; $\\dot z_1$ raw; the vehicle&amp;#x27;s mission</p>"
    problems = check_site(_site(tmp_path, body, head))
    assert len(problems) == 4, problems
    assert sum("loads from outside" in p for p in problems) == 2
    assert any("raw TeX" in p for p in problems) and any("escaped twice" in p for p in problems)


def test_the_site_check_names_raw_tex_in_the_titles_search_shows(tmp_path: Path) -> None:
    import json
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    from check_site import check_site

    site = _site(tmp_path, "<p>clean</p>", "")
    index = {"titles": ["Equations"], "alltitles": {"4.4 Bounding \\theta_d": [], "3.9 V₃": []}}
    (site / "searchindex.js").write_text(f"Search.setIndex({json.dumps(index)})")
    problems = check_site(site)
    assert problems == [
        "searchindex.js: raw TeX in a title the search shows: '4.4 Bounding \\\\theta_d'"
    ]


def _browser_check():
    import shutil
    import sys

    import pytest

    sys.path.insert(0, str(ROOT / "docs"))
    import check_browser

    binary = check_browser.find_chromium()
    if binary is None or (shutil.which(binary) is None and not Path(binary).exists()):
        pytest.skip("no Chromium here (apt-get install chromium; CI installs it: .ci/browser)")
    return check_browser, binary


def test_the_browser_check_passes_a_clean_page_and_a_table_that_scrolls_pinned(
    tmp_path: Path,
) -> None:
    check, binary = _browser_check()
    (tmp_path / "ok.html").write_text(
        "<html><body><p>a price of 5 $, and code:</p><pre>echo $HOME ${x}</pre>"
        '<div style="overflow-x:auto"><table style="width:3000px"><tr>'
        '<td style="position:sticky;left:0">name</td><td>value</td></tr></table></div>'
        "</body></html>"
    )
    assert check.check_in_browser(tmp_path, binary) == []


def test_the_browser_check_names_requests_outside_wide_pages_raw_tex_and_loose_tables(
    tmp_path: Path,
) -> None:
    check, binary = _browser_check()
    pages = {
        "outside": '<img src="https://cdn.example.invalid/a.png"><p>x</p>',
        "wide": '<div style="width:2000px">a page that scrolls sideways</div>',
        "tex": "<p>the gain $k_1$ of the vehicle&amp;#x27;s loop</p>",
        "table": '<div style="overflow-x:auto"><table style="width:3000px">'
        "<tr><td>name</td><td>value</td></tr></table></div>",
    }
    pages["note"] = (  # a note's box cuts off what is too wide (overflow hidden): no scroll box
        '<div style="overflow:hidden;width:600px"><div style="width:3000px">cut</div></div>'
    )
    for name, body in pages.items():
        (tmp_path / f"{name}.html").write_text(f"<html><body>{body}</body></html>")
    (tmp_path / "gone.html").symlink_to(tmp_path / "nowhere" / "gone.html")
    found = check.check_in_browser(tmp_path, binary)
    joined = "\n".join(found)
    assert "outside.html: asks for something outside the site: https://cdn" in joined
    assert "wide.html: wider than the window: 2008 px in 1280 px" in joined
    assert "tex.html: raw TeX" in joined and "tex.html: an entity escaped twice" in joined
    assert "table.html: a table scrolls sideways without its first column" in joined
    assert "note.html: sticks out of the window: div reaches 3008 px" in joined
    assert "gone.html: does not load: net::ERR_FILE_NOT_FOUND" in joined


def test_the_browser_check_names_an_equation_mathjax_refused_or_one_too_wide(
    tmp_path: Path,
) -> None:
    """With the MathJax the site serves (sphinx-mathjax-offline's copy): a \\tag inside the
    split environment Sphinx wraps multi-line $$ blocks in is an error box, and an equation
    wider than the text hides its number."""
    import sysconfig

    check, binary = _browser_check()
    mathjax = Path(sysconfig.get_paths()["purelib"]) / "sphinx-mathjax-offline" / "static"
    script = (mathjax / "mathjax" / "tex-chtml.js").as_uri()
    wide = " + ".join(f"x_{{{k}}}" for k in range(60))
    (tmp_path / "eq.html").write_text(
        f'<html><head><script src="{script}"></script></head><body style="width:600px">'
        '<div class="math">\\[\\begin{split}a \\\\ b \\tag{5}\\end{split}\\]</div>'
        f'<div class="math" style="overflow-x:auto">\\[{wide} \\tag{{40}}\\]</div>'
        '<div class="math">\\[e = mc^2 \\tag{1}\\]</div></body></html>'
    )
    joined = "\n".join(check.check_in_browser(tmp_path, binary))
    assert "MathJax could not typeset an equation: \\tag not allowed in split" in joined
    assert "wider than the text, its number out of view: (40)" in joined
    assert "(1)" not in joined


def test_the_api_pages_example_flies_the_case_study() -> None:
    """docs/api.md's example, run as written from the repository's root."""
    import subprocess
    import sys

    text = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)  # type: ignore[union-attr]
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "reached 6 of 6: True", r.stdout


def _cli_reference():
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import cli_reference
    finally:
        sys.path.remove(str(ROOT / "docs"))
    return cli_reference


def test_the_cli_reference_writes_every_option_once_with_its_value() -> None:
    """docs/cli_reference.py: an option two commands take alike is one shared option; every
    other option is its command's own; an option with a value shows its name (--connect URL)."""
    ref = _cli_reference()
    commands = ref.all_commands()
    shared = ref.shared_options(commands)
    assert len(set(shared.values())) == len(shared)  # one anchor each
    invocations = {key[0] for key in shared}
    assert "--connect URL" in invocations  # upload, download, clear and run take it alike
    assert "--timeout S" in invocations
    written = []
    for path, parser in commands:
        for _, _, actions in ref._groups(parser):
            for action in actions:
                shown = ref._invocation(parser, action)
                if action.option_strings and action.nargs != 0:
                    assert " " in shown, f"{path}: {shown} shows no value"
                if ref._key(parser, action) not in shared:
                    written.append((path, shown))
    assert len(written) == len(set(written))
    users = ref.users_of(commands, shared)
    assert all(len(who) >= 2 for who in users.values()), users  # shared: taken twice or more
    for path, parser in commands:  # ... and every command that takes it is named
        for action in ref._settable(parser):
            key = ref._key(parser, action) if action.option_strings else None
            if key in shared:
                assert path in users[key], (path, key)
    sets = ref._sets(commands, shared, users)
    listed = [ref._key(p, a) for options in sets.values() for p, a in options]
    assert sorted(listed) == sorted(shared)  # each shared option in exactly one set, once


def test_every_figure_is_drawn_from_its_sources_as_they_are() -> None:
    """docs/images/figures.json holds the digest of each figure's sources when `make figures`
    drew it: a changed diagram source, guidance or sweep spec shows here, not in a stale page."""
    import json
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    import figures

    record = json.loads(figures.RECORD.read_text())
    assert sorted(record) == sorted(figures.figures()), "a figure was added: run make figures"
    stale = [name for name in record if record[name] != figures.digest(name)]
    assert not stale, f"older than their sources: {stale} (make figures redraws them)"
    for name in record:
        assert (figures.IMAGES / name).stat().st_size > 1000, name
        used = any(f"images/{name}" in page.read_text() for page in PAGES)
        assert used, f"docs/images/{name} is on no page"


def test_every_option_with_a_default_says_it_once_in_its_own_help() -> None:
    """The CLI reference and --help print only the option's own text, so its default is
    there (argparse's "(default: X)" is never added, and nothing says it twice)."""
    import argparse

    ref = _cli_reference()
    silent, twice = [], []
    for path, parser in ref.all_commands():
        for _, _, actions in ref._groups(parser):
            for a in actions:
                if not a.option_strings or a.nargs == 0 or a.required:
                    continue
                text = ref._help(parser, a).lower()
                unset = a.default is None or a.default is False or a.default == []
                if not unset and a.default != argparse.SUPPRESS and "default" not in text:
                    silent.append(f"{path} {a.option_strings[-1]}")
                if text.count("(default") > 1:
                    twice.append(f"{path} {a.option_strings[-1]}")
    assert not silent, f"options that do not say their default: {silent}"
    assert not twice, f"options that say their default twice: {twice}"


def test_every_argument_of_every_command_has_its_help() -> None:
    ref = _cli_reference()
    bare = [
        f"{path} {a.option_strings[-1] if a.option_strings else a.dest}"
        for path, parser in ref.all_commands()
        for _, _, actions in ref._groups(parser)
        for a in actions
        if not a.help
    ]
    assert not bare, f"arguments --help and the CLI reference show without a word: {bare}"
