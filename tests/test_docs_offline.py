"""The docs site works offline: no page loads a script, a stylesheet or a font from another host (issue 30).

- ``mkdocs.yml`` names no external ``extra_javascript`` / ``extra_css`` entry and turns the theme's Google
  Fonts off (``theme: font: false``: the system fonts);
- MathJax is the vendored ``docs/javascripts/mathjax/tex-svg.js`` (MathJax 3.2.2, TeX input, SVG output with
  the fonts inside: one self-contained file), byte for byte the recorded file, with its Apache-2.0 licence
  beside it, loaded after its configuration ``docs/javascripts/mathjax.js``, which points MathJax nowhere else;
- (slow) the built site: no page or stylesheet loads anything from a URL with a host, and every page with a
  formula loads the vendored MathJax;
- (slow, where Chromium is installed) served on 127.0.0.1 to headless Chromium, every page with formulas has them
  all typeset (one ``mjx-container`` per ``arithmatex`` element, no ``merror``) and logs no script error.

The checks skip outside a source checkout (no ``mkdocs.yml``), as those of ``tests/test_docs.py``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from functools import partial
from html.parser import HTMLParser
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MKDOCS_YML = ROOT / "mkdocs.yml"
DOCS = ROOT / "docs"
MATHJAX_CONFIG = "javascripts/mathjax.js"
MATHJAX = "javascripts/mathjax/tex-svg.js"
#: ``npm pack mathjax@3.2.2``, ``package/es5/tex-svg.js``; a new version changes this hash on purpose.
MATHJAX_SHA256 = "d4295dc33744836935c1399feece5159577b34c5c8ffb9f1c6324cd82e03a882"

needs_docs = pytest.mark.skipif(not MKDOCS_YML.is_file(), reason="not a source checkout (no mkdocs.yml)")

#: A URL with a scheme (``https:``, ``http:``, ``ftp:``) or protocol-relative (``//host/...``); ``data:`` is local.
EXTERNAL = re.compile(r"^\s*(?:(?!data:)[a-zA-Z][a-zA-Z0-9+.-]*:|//)")
CSS_URL = re.compile(r"""(?:url\(\s*|@import\s+)["']?([^"')\s;]+)""")
#: Link relations by which a browser fetches the target while loading a page (not plain hyperlinks).
FETCHING_RELS = {"stylesheet", "preconnect", "preload", "modulepreload", "prefetch", "dns-prefetch", "icon",
                 "manifest"}  # fmt: skip


def is_external(url: str) -> bool:
    """Whether ``url`` names another host (a scheme other than ``data:``, or ``//host``)."""
    return bool(EXTERNAL.match(url))


def _config() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load(MKDOCS_YML.read_text(encoding="utf-8"))


def _entries(config: dict, key: str) -> list[str]:
    """The paths of ``extra_javascript`` or ``extra_css`` (plain strings or ``{path: ...}`` mappings)."""
    return [e["path"] if isinstance(e, dict) else e for e in config.get(key) or []]


def test_is_external():
    assert is_external("https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js")
    assert is_external("//fonts.googleapis.com/css?family=Roboto")
    assert is_external("HTTP://example.org/x.css")
    assert not is_external("javascripts/mathjax.js")
    assert not is_external("../../assets/stylesheets/main.css")
    assert not is_external("/assets/x.js")
    assert not is_external("data:image/svg+xml;charset=utf-8,<svg/>")


@needs_docs
def test_mkdocs_yml_loads_nothing_from_another_host():
    config = _config()
    external = [e for key in ("extra_javascript", "extra_css") for e in _entries(config, key) if is_external(e)]
    assert not external, f"mkdocs.yml loads files from another host (the site breaks offline): {external}"
    font = config["theme"].get("font")
    assert font is False, f"theme.font is {font!r}: Material then loads Google Fonts; set 'font: false'"
    missing = [e for e in _entries(config, "extra_javascript") + _entries(config, "extra_css")
               if not (DOCS / e).is_file()]  # fmt: skip
    assert not missing, f"mkdocs.yml names files that docs/ does not have: {missing}"


@needs_docs
def test_mathjax_is_the_vendored_file_after_its_configuration():
    scripts = _entries(_config(), "extra_javascript")
    assert MATHJAX in scripts, f"mkdocs.yml does not load the vendored MathJax {MATHJAX}: {scripts}"
    assert MATHJAX_CONFIG in scripts, f"mkdocs.yml does not load the MathJax configuration: {scripts}"
    assert scripts.index(MATHJAX_CONFIG) < scripts.index(MATHJAX), "MathJax reads its configuration when it loads"
    digest = hashlib.sha256((DOCS / MATHJAX).read_bytes()).hexdigest()
    assert digest == MATHJAX_SHA256, f"{MATHJAX} is not the recorded MathJax 3.2.2 es5/tex-svg.js (sha256 {digest})"
    licence = (DOCS / MATHJAX).with_name("LICENSE").read_text(encoding="utf-8")
    assert "Apache License\n                           Version 2.0" in licence, "the MathJax licence is not beside it"
    config = (DOCS / MATHJAX_CONFIG).read_text(encoding="utf-8")
    assert "://" not in config, f"{MATHJAX_CONFIG} names a URL: MathJax would load components from another host"


class _Loads(HTMLParser):
    """The URLs a page makes the browser fetch: script, img, iframe, source, audio, video, embed sources,
    fetching link relations and inline ``style`` blocks' ``url()`` / ``@import``."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self.scripts: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag in {"script", "img", "iframe", "source", "audio", "video", "embed"} and a.get("src"):
            self.urls.append(a["src"])
            if tag == "script":
                self.scripts.append(a["src"])
        elif tag == "link" and FETCHING_RELS & set(a.get("rel", "").lower().split()) and a.get("href"):
            self.urls.append(a["href"])
        self.urls += CSS_URL.findall(a.get("style", ""))
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.urls += CSS_URL.findall(data)


def test_loads_parser():
    page = _Loads()
    page.feed(
        '<link rel="preconnect" href="https://fonts.gstatic.com" crossorigin><link rel="stylesheet" href="a.css">'
        '<a href="https://example.org/">a link</a><script src="https://unpkg.com/x.js"></script>'
        '<style>@import "https://fonts.googleapis.com/css"; p {background: url(img/b.png)}</style>'
        '<img src="data:image/png;base64,AA"><div style="background: url(//cdn.example/c.png)"></div>'
    )
    assert page.urls == ["https://fonts.gstatic.com", "a.css", "https://unpkg.com/x.js",
                         "https://fonts.googleapis.com/css", "img/b.png", "data:image/png;base64,AA",
                         "//cdn.example/c.png"]  # fmt: skip
    assert page.scripts == ["https://unpkg.com/x.js"]


def _mkdocs_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("mkdocs", "material", "mkdocstrings_handlers"))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site, built strictly into a temporary folder (once for this module's slow tests)."""
    if not MKDOCS_YML.is_file():
        pytest.skip("not a source checkout (no mkdocs.yml)")
    if not _mkdocs_available():
        pytest.skip('mkdocs-material, mkdocstrings missing: pip install ".[docs]"')
    out = tmp_path_factory.mktemp("docs") / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(MKDOCS_YML),
         "--site-dir", str(out)],
        cwd=ROOT, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"}, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stderr[-4000:]}"
    return out


def _pages_with_math(site: Path) -> list[str]:
    """The pages (relative paths) with a formula of ``pymdownx.arithmatex``."""
    pages = site.rglob("*.html")
    return sorted(str(p.relative_to(site)) for p in pages if 'class="arithmatex"' in p.read_text(encoding="utf-8"))


@pytest.mark.slow
def test_built_site_loads_nothing_from_another_host(site):
    external: dict[str, list[str]] = {}
    with_math = _pages_with_math(site)
    for page in sorted(site.rglob("*.html")):
        loads = _Loads()
        loads.feed(page.read_text(encoding="utf-8"))
        name = str(page.relative_to(site))
        external.update({name: bad} if (bad := [u for u in loads.urls if is_external(u)]) else {})
        if name in with_math:
            assert any(s.endswith(MATHJAX) for s in loads.scripts), f"{name} has formulas but no {MATHJAX}"
    for sheet in sorted(site.rglob("*.css")):
        bad = [u for u in CSS_URL.findall(sheet.read_text(encoding="utf-8")) if is_external(u)]
        external.update({str(sheet.relative_to(site)): bad} if bad else {})
    assert not external, f"the built site loads from other hosts (it breaks offline): {external}"
    # the API reference typesets the docstrings' formulas (``.. math::``): the check above saw them
    assert "api/sim/index.html" in with_math, f"no formula on the API page of sosmc_gym.sim: {with_math}"


def _chromium() -> str | None:
    return next((path for name in ("chromium", "chromium-browser") if (path := shutil.which(name))), None)


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        pass


@pytest.mark.slow
@pytest.mark.skipif(_chromium() is None, reason="no chromium to render the site (apt-get install chromium)")
def test_formulas_typeset_in_a_browser_without_script_errors(site):
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(_QuietHandler, directory=str(site)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    pages = _pages_with_math(site)
    assert pages, "no page of the site has a formula"
    try:
        for name in pages:
            url = f"http://127.0.0.1:{server.server_address[1]}/{name.removesuffix('index.html')}"
            with tempfile.TemporaryDirectory() as profile:
                proc = subprocess.run(
                    [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
                     "--virtual-time-budget=8000", "--dump-dom", url],
                    capture_output=True, text=True, timeout=300,
                )  # fmt: skip
            dom = proc.stdout
            expected = dom.count('class="arithmatex"')
            assert expected, f"{url}: Chromium returned no page with formulas (exit {proc.returncode})"
            typeset = dom.count("<mjx-container")
            assert typeset == expected, f"{url}: {typeset} of its {expected} formulas typeset by MathJax"
            assert not re.search(r'<g\b[^>]*data-mml-node="merror"', dom), f"{url}: MathJax reports a TeX error"
            errors = [line for line in proc.stderr.splitlines()
                      if ":CONSOLE" in line and re.search(r"Uncaught|Error|Failed", line)]  # fmt: skip
            assert not errors, f"{url}: script errors in the browser console: {errors}"
    finally:
        server.shutdown()
        server.server_close()
