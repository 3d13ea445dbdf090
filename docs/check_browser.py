"""Open every page of the built site in headless Chromium, as a reader's browser at 1,280 px
would, after its scripts ran (MathJax typeset the equations), and fail naming the page when it

- asks for anything outside the site (any request whose address is not file:, data:, blob:
  or about:): the site must read offline;
- is wider than the window (the page scrolls sideways), or holds an element that sticks out
  past the window's right edge, other than inside an element that scrolls by itself (a wide
  table's scroll box, code), or holds a table that scrolls sideways with its first column,
  which names the rows, scrolling away (docs/_static/wpt.css pins it);
- shows raw TeX (`$...$`, `$$`, `\\(`) or an entity escaped twice (`&#x27;`) in the text a
  reader sees, outside code, or an equation MathJax could not typeset (its error box, e.g.
  "\\tag not allowed in split environment"), or a displayed equation wider than the text,
  which scrolls and hides its number.

The browser is Debian's `chromium` (or $CHROMIUM), driven over the DevTools protocol on a
pipe (`--remote-debugging-pipe`: no port is opened), with the flags that keep it from trying
hosts this machine cannot reach. Without a Chromium it says so and exits 0: `make docs` on a
machine without one still builds and checks the site (docs/check_site.py); CI installs one
(.ci/browser). Run: python docs/check_browser.py out/docs
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

WIDTH, HEIGHT = 1280, 900  # px: a laptop's window
PAGE_TIMEOUT_S = 30.0
FLAGS = (
    "--headless",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--mute-audio",
    "--disable-dev-shm-usage",  # a container's /dev/shm may be 64 MB
    f"--window-size={WIDTH},{HEIGHT}",
    "--remote-debugging-pipe",
)
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:")

#: run in each page once it loaded: the overflow and the text a reader sees, as JSON
PROBE = r"""
(async () => {
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
  const width = document.documentElement.clientWidth;
  const scrolls = (el) => {
    for (let e = el; e && e !== document.body; e = e.parentElement) {
      const s = getComputedStyle(e);
      if (["auto", "scroll"].includes(s.overflowX) && e.scrollWidth > e.clientWidth - 1)
        return true;  // (overflow hidden is no scroll box: what it cuts off is reported)
      if (e.tagName === "PRE") return true;
    }
    return false;
  };
  const wide = [];
  for (const el of document.body.querySelectorAll("*")) {
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.right <= width + 1) continue;
    if (getComputedStyle(el).position === "fixed") continue;
    if (scrolls(el.parentElement) || scrolls(el)) continue;
    const name = el.tagName.toLowerCase() + (el.id ? "#" + el.id : "") +
      (el.className && typeof el.className === "string" ? "." + el.className.split(" ")[0] : "");
    wide.push(`${name} reaches ${Math.round(r.right)} px`);
    if (wide.length >= 3) break;
  }
  const unpinned = [];  // a table that scrolls sideways keeps the column that names its rows
  for (const table of document.body.querySelectorAll("table")) {
    const box = table.parentElement;  // the page's tables: each in a box that scrolls
    if (!box || !["auto", "scroll"].includes(getComputedStyle(box).overflowX)) continue;
    if (table.offsetWidth <= box.clientWidth + 1) continue;
    const first = table.querySelector("tr > :first-child");
    if (first && getComputedStyle(first).position !== "sticky")
      unpinned.push((table.id || table.className || "table") + "");
  }
  const texOf = (eq) => {  // the equation's TeX, by its \\tag if it has one, for the message
    const item = window.MathJax && MathJax.startup.document.getMathItemsWithin(eq)[0];
    const tex = item ? item.math : eq.textContent;
    const tag = tex.match(/\\tag\{([^}]*)\}/);
    return tag ? `(${tag[1]})` : tex.replace(/\s+/g, " ").slice(0, 60);
  };
  const clipped = [];  // a displayed equation wider than the text: its number scrolls away
  for (const eq of document.body.querySelectorAll("mjx-container[display='true']")) {
    const box = eq.closest(".math") || eq.parentElement;
    if (box && box.scrollWidth > box.clientWidth + 1)
      clipped.push(texOf(eq));
  }
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  const texts = [];
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    const p = n.parentElement;
    if (!p || p.closest("pre, code, kbd, samp, script, style, mjx-container, .math, noscript"))
      continue;
    if (p.closest("[hidden], .visually-hidden") || !p.getClientRects().length) continue;
    texts.push(n.textContent);
  }
  return JSON.stringify({
    scroll_width: document.documentElement.scrollWidth, width, wide, unpinned, clipped,
    text: texts.join(" "),
    math: document.querySelectorAll("mjx-container").length,
    unrendered: document.querySelectorAll(".math:not(:has(mjx-container))").length,
    errors: Array.from(document.querySelectorAll("mjx-merror"),
                       (e) => e.getAttribute("data-mjx-error") || e.textContent).slice(0, 5),
  });
})()
"""


class BrowserError(RuntimeError):
    """Chromium did not start, or stopped answering."""


class NoAnswerError(BrowserError):
    """Chromium is running but did not answer in time (a page that never finishes loading)."""


class Chromium:
    """One headless Chromium, driven over the DevTools protocol on a pipe (fds 3 and 4)."""

    def __init__(self, binary: str) -> None:
        self._profile = tempfile.mkdtemp(prefix="wpt-docs-chromium-")
        self._log = open(Path(self._profile) / "stderr.log", "w+b")  # noqa: SIM115 (closed in close)
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        args = [binary, *FLAGS, f"--user-data-dir={self._profile}", "about:blank"]
        if os.geteuid() == 0:
            args.insert(1, "--no-sandbox")  # Chromium's sandbox refuses root

        def pipes() -> None:  # in the child: the protocol's fds are 3 (in) and 4 (out)
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 100) for fd in (to_browser_r, from_browser_w)]
            os.dup2(high[0], 3)  # through fds above 100: either end may itself be 3 or 4
            os.dup2(high[1], 4)

        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            preexec_fn=pipes,
            pass_fds=(3, 4),  # kept open once preexec_fn set them
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = PAGE_TIMEOUT_S) -> dict[str, Any]:  # fmt: skip
        """One command; its result (BrowserError on an error or no answer in time)."""
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        try:
            os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        except BrokenPipeError:
            raise BrowserError(self._exited()) from None
        end = time.monotonic() + timeout
        while True:
            reply = self._read(end)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, session: str, timeout: float = PAGE_TIMEOUT_S) -> None:
        end = time.monotonic() + timeout
        while not any(e.get("method") == method and e.get("sessionId") == session
                      for e in self.events):  # fmt: skip
            self.events.append(self._read(end))

    def _read(self, end: float) -> dict[str, Any]:
        import select

        while b"\0" not in self._buffer:
            left = end - time.monotonic()
            ready, _, _ = select.select([self._from_browser], [], [], max(0.0, left))
            if not ready:
                raise NoAnswerError(f"no answer from Chromium within {PAGE_TIMEOUT_S:.0f} s")
            chunk = os.read(self._from_browser, 1 << 16)
            if not chunk:
                raise BrowserError(self._exited())
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def _exited(self) -> str:
        """Why the browser is gone: its status and the last of what it said."""
        try:
            status: object = self.proc.wait(5)
        except subprocess.TimeoutExpired:
            status = "still running, its pipe closed"
        self._log.seek(0)
        said = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
        return f"Chromium exited (status {status})" + (f": {' / '.join(said)}" if said else "")

    def new_tab(self) -> tuple[str, str]:
        """A blank tab: (its target id, the session that drives it)."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})
        return target, session["sessionId"]

    def load(self, session: str, url: str) -> str | None:
        """Open `url` in the tab and wait for its load event; the browser's error text if it
        does not load (net::ERR_FILE_NOT_FOUND), else None."""
        self.send("Page.enable", session=session)
        nav = self.send("Page.navigate", {"url": url}, session=session)
        if nav.get("errorText"):
            return str(nav["errorText"])
        self.wait_event("Page.loadEventFired", session)
        return None

    def evaluate(self, session: str, expression: str) -> dict[str, Any]:
        """Run `expression` in the tab, awaiting a promise; Runtime.evaluate's reply."""
        params = {"expression": expression, "awaitPromise": True, "returnByValue": True}
        return self.send("Runtime.evaluate", params, session=session)

    def close(self) -> None:
        with contextlib.suppress(BrowserError, OSError):
            self.send("Browser.close", timeout=5)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._to_browser, self._from_browser):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)


def find_chromium() -> str | None:
    """$CHROMIUM, else Debian's `chromium` or a `chromium-browser` on PATH; None when there is
    none, or when CHROMIUM=none (a browser that is there but cannot run headless)."""
    if os.environ.get("CHROMIUM"):
        return None if os.environ["CHROMIUM"] == "none" else os.environ["CHROMIUM"]
    return shutil.which("chromium") or shutil.which("chromium-browser")


def check_page(browser: Chromium, page: Path) -> list[str]:
    """The problems of one page, as its reader's browser shows it."""
    from check_site import DOUBLE_ESCAPED, RAW_MATH

    target, session = browser.new_tab()
    problems: list[str] = []
    try:
        browser.send("Network.enable", session=session)
        browser.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False},
            session=session,
        )
        browser.events.clear()
        error = browser.load(session, page.resolve().as_uri())
        if error:
            return [f"does not load: {error}"]
        probe = browser.evaluate(session, PROBE)
        if "exceptionDetails" in probe:
            detail = probe["exceptionDetails"].get("exception", {}).get("description", "")
            first = detail.splitlines()[0] if detail else probe["exceptionDetails"].get("text")
            return [f"the page probe failed in this Chromium: {first}"]
        seen = json.loads(probe["result"]["value"])
        for event in browser.events:
            if event.get("method") == "Network.requestWillBeSent":
                url = event["params"]["request"]["url"]
                if not url.startswith(LOCAL_SCHEMES):
                    problems.append(f"asks for something outside the site: {url}")
        if seen["scroll_width"] > seen["width"] + 1:
            problems.append(
                f"wider than the window: {seen['scroll_width']} px in {seen['width']} px"
            )
        problems += [f"sticks out of the window: {w}" for w in seen["wide"]]
        problems += [
            f"a table scrolls sideways without its first column in view: {t}"
            for t in seen["unpinned"]
        ]
        problems += [f"MathJax could not typeset an equation: {e}" for e in seen["errors"]]
        problems += [
            f"a displayed equation is wider than the text, its number out of view: {c}"
            for c in seen["clipped"]
        ]
        if seen["unrendered"]:
            problems.append(f"{seen['unrendered']} equations MathJax did not typeset")
        text = seen["text"]
        for what, pattern in (("raw TeX", RAW_MATH), ("an entity escaped twice", DOUBLE_ESCAPED)):
            if m := pattern.search(text):
                problems.append(
                    f"{what} on the page: {text[max(0, m.start() - 30) : m.end() + 30]!r}"
                )
    finally:
        with contextlib.suppress(BrowserError):  # the first error is the one to tell
            browser.send("Target.closeTarget", {"targetId": target})
    return problems


def check_in_browser(site: Path, binary: str) -> list[str]:
    """Every problem of every page under `site`, as 'PAGE: problem'."""
    pages = [p for p in sorted(site.rglob("*.html")) if not {"_static", "_sources"} & set(p.parts)]
    found: list[str] = []
    browser = Chromium(binary)
    try:
        for page in pages:
            try:
                problems = check_page(browser, page)
            except NoAnswerError as exc:  # this page; the others are still checked
                problems = [f"{exc} (the page did not finish loading)"]
            found += [f"{page.relative_to(site)}: {p}" for p in problems]
    finally:
        browser.close()
    return found


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print("usage: python docs/check_browser.py SITE_DIR (e.g. out/docs)", file=sys.stderr)
        return 2
    binary = find_chromium()
    if binary is None:
        print(
            "check_browser: no Chromium here, or CHROMIUM=none (apt-get install chromium, or "
            "set CHROMIUM to one): the pages were not opened in a browser"
        )
        return 0
    site = Path(argv[0])
    t0 = time.monotonic()
    try:
        found = check_in_browser(site, binary)
    except (BrowserError, OSError) as exc:
        print(
            f"check_browser: {binary}: {exc} (CHROMIUM=none skips this check, "
            "CHROMIUM=PATH picks another browser)",
            file=sys.stderr,
        )
        return 1
    for line in found:
        print(f"check_browser: {line}", file=sys.stderr)
    n = sum(1 for p in site.rglob("*.html") if not {"_static", "_sources"} & set(p.parts))
    verdict = f"{len(found)} problems" if found else "no problem"
    print(
        f"check_browser: {n} pages opened at {WIDTH} px in {time.monotonic() - t0:.0f} s: {verdict}"
    )
    return 1 if found else 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    raise SystemExit(main(sys.argv[1:]))
