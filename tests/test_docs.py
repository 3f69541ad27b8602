"""The README is a front page whose links resolve, the docs site builds strictly, CITATION.cff is sound.

- README.md is at most 15000 bytes and every relative link or image in it names a file or folder of the
  repository (outside code spans and code blocks; ``#anchors`` and URLs are left to the site build);
- ``mkdocs build --strict`` (``mkdocs.yml``: broken links, images and anchors in ``docs/``, pages missing from
  the navigation and docstring problems are errors) succeeds into a temporary folder;
- the README keeps the set-up command that ``.ci/run`` runs;
- ``CITATION.cff`` is CFF 1.2.0 with the version and license of ``pyproject.toml`` and a preferred citation;
- the griffe extension of the API reference (``docs/_griffe/rst_to_markdown.py``) rewrites reST as Markdown.
- docs/rl.md's design tables (memory, reward) are the rows ``benchmarks/memory_designs.py`` wrote.

The checks of the docs skip outside a source checkout (an sdist without ``.git`` and ``mkdocs.yml``).
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MAX_README_BYTES = 15000

#: A source checkout, with the docs (an sdist may carry README.md without docs/, mkdocs.yml, CITATION.cff).
CHECKOUT = (ROOT / ".git").exists() or (ROOT / "mkdocs.yml").is_file()
needs_docs = pytest.mark.skipif(not CHECKOUT, reason="not a source checkout (no .git, no mkdocs.yml)")

FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.S | re.M)
CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'][^)]*[\"'])?\s*\)")
REFERENCE_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+[\"'(].*)?$", re.M)
HTML_SRC = re.compile(r"<(?:img|a|source)\b[^>]*?\b(?:src|href)\s*=\s*[\"']([^\"']+)[\"']", re.I)


def relative_targets(markdown: str) -> list[str]:
    """Relative link and image targets of a Markdown text, without their ``#anchor`` or ``?query``.

    Code blocks and code spans are ignored; so are URLs with a scheme (``https:``, ``mailto:``), protocol-
    relative and absolute paths, and pure anchors.
    """
    text = CODE_SPAN.sub("", FENCE.sub("", markdown))
    found = INLINE_LINK.findall(text) + REFERENCE_DEF.findall(text) + HTML_SRC.findall(text)
    out = []
    for target in found:
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith(("/", "#")):
            continue
        path = re.split(r"[#?]", target, maxsplit=1)[0]
        if path:
            out.append(path)
    return out


def test_relative_targets_parser():
    text = (
        "See [a](docs/a.md#sec 'title') and ![b](docs/images/b.png), [c](https://x.org/c.md), [d](#top),\n"
        "`[e](inline/code.md)`, [f](<docs/f.md>) and [g][ref].\n\n"
        "```python\nx = [h](fenced/code.md)\n```\n\n"
        '[ref]: CITATION.cff "the file"\n<img src="docs/images/i.gif" alt="i"> [j](mailto:me@x.org)\n'
    )
    assert relative_targets(text) == ["docs/a.md", "docs/images/b.png", "docs/f.md", "CITATION.cff",
                                      "docs/images/i.gif"]  # fmt: skip


def test_readme_is_a_front_page():
    size = len(README.read_bytes())
    assert size <= MAX_README_BYTES, f"README.md is {size} bytes, more than {MAX_README_BYTES}: move sections to docs/"


@needs_docs
def test_readme_relative_links_resolve():
    targets = relative_targets(README.read_text(encoding="utf-8"))
    assert targets, "the README links no docs page"
    missing = sorted({t for t in targets if not (ROOT / t).exists()})
    assert not missing, f"README.md links to files that do not exist (relative to the repository root): {missing}"
    assert any(t.startswith("docs/") and t.endswith(".md") for t in targets), "the README links no page of docs/"


@needs_docs
def test_readme_keeps_the_ci_test_command():
    ci = ROOT / ".ci" / "run"
    if not ci.is_file():
        pytest.skip("no .ci/run here")
    blocks = re.findall(r"```bash\n(.*?)\n```", README.read_text(encoding="utf-8"), re.S)
    test_cmd = next((b for b in blocks if b.startswith("python3 -m venv") and b.endswith("python -m pytest")), None)
    assert test_cmd is not None, "the README lost its one-line test set-up command"
    ci_lines = [line.strip() for line in ci.read_text().splitlines()]
    steps = [s.strip() for s in test_cmd.split("&&")]
    for step in steps[2:]:  # after creating and activating the venv
        assert step in ci_lines, f"README step {step!r} is not what .ci/run runs"


def _pyproject() -> dict:
    try:
        import tomllib
    except ImportError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


@needs_docs
def test_citation_cff():
    yaml = pytest.importorskip("yaml")
    path = ROOT / "CITATION.cff"
    assert path.is_file(), "CITATION.cff is missing"
    cff = yaml.safe_load(path.read_text(encoding="utf-8"))
    project = _pyproject()
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors"):
        assert cff.get(key), f"CITATION.cff needs {key!r}"
    assert cff["type"] == "software"
    assert project["name"] in cff["title"]
    assert str(cff["version"]) == project["version"], "CITATION.cff's version differs from pyproject.toml's"
    assert cff["license"] == project["license"]  # an SPDX expression in both
    paper = cff["preferred-citation"]
    for key in ("type", "title", "authors"):
        assert paper.get(key), f"preferred-citation needs {key!r}"
    assert paper["title"] == "Second order sliding mode control with adaptation"
    for person in [*cff["authors"], *paper["authors"]]:
        assert person.get("name") or person.get("family-names"), f"an author needs a name: {person}"
    if "repository-code" in cff:
        assert re.match(r"^https?://", cff["repository-code"])


def _mkdocs_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("mkdocs", "material", "mkdocstrings_handlers"))


@needs_docs
@pytest.mark.skipif(not _mkdocs_available(), reason='mkdocs-material, mkdocstrings missing: pip install ".[docs]"')
def test_mkdocs_build_strict(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    assert (ROOT / "mkdocs.yml").is_file(), "mkdocs.yml is missing"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
         "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stderr[-4000:]}"
    site = tmp_path / "site"
    assert (site / "index.html").is_file()
    assert (site / "api" / "sim" / "index.html").is_file()
    api = (site / "api" / "sim" / "index.html").read_text(encoding="utf-8")
    assert 'id="sosmc_gym.sim.params.PlantParams"' in api, "the API reference lacks PlantParams"


def _rst_module():
    pytest.importorskip("griffe")
    path = ROOT / "docs" / "_griffe" / "rst_to_markdown.py"
    spec = importlib.util.spec_from_file_location("rst_to_markdown", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_docs
def test_griffe_extension_rewrites_rest():
    rst = _rst_module()
    doc = (
        "Summary.\n\n>>> import sosmc_gym\n>>> x = [1][0]\n\n.. math::\n\n    a = b\n\n    c = d\n\n"
        ".. warning::\n   Do not.\n\nExamples\n--------\n>>> 1 + 1\n2\n"
    )
    out = rst.convert_blocks(doc)
    assert "```pycon\n>>> import sosmc_gym\n>>> x = [1][0]\n```" in out
    assert "$$\na = b\n$$" in out
    assert "$$\nc = d\n$$" in out
    assert "!!! warning\n    Do not." in out
    assert out.endswith("Examples\n--------\n>>> 1 + 1\n2"), "an Examples section is griffe's to parse"
    role = rst.convert_roles("see :func:`~sosmc_gym.envs.evaluation.evaluate` and :mod:`numpy`")
    assert '<autoref identifier="sosmc_gym.envs.evaluation.evaluate" optional><code>evaluate</code></autoref>' in role
    assert '<autoref identifier="numpy" optional><code>numpy</code></autoref>' in role
    assert ":func:" not in role


def test_spec_page_is_the_projects_specification() -> None:
    """docs/spec.md carries the specification's sections unchanged (checked where the project's shared/ is beside)."""
    shared = ROOT.parent / "shared" / "SPEC.md"
    if not shared.exists():
        pytest.skip("the project's shared/SPEC.md is not beside this checkout")
    page = (ROOT / "docs" / "spec.md").read_text()
    spec = shared.read_text()
    sections = spec[spec.index("\n## 1."):]
    assert sections in page, "docs/spec.md differs from shared/SPEC.md: copy its sections again"


@pytest.mark.parametrize("stem", ["memory_designs", "reward_designs", "turning_designs", "schedule_designs",
                                  "wide_designs", "wide_memory_designs"])
def test_the_design_tables_of_docs_rl_are_the_benchmark_output(stem):
    """docs/rl.md's memory, reward, turning, schedule, wide and wide-memory tables are, row for row, what
    ``benchmarks/memory_designs.py`` wrote."""
    out, page = ROOT / "benchmarks" / f"{stem}.md", ROOT / "docs" / "rl.md"
    if not (out.is_file() and page.is_file()):
        pytest.skip("not a source checkout")
    table = out.read_text().split("\n\n")[0].splitlines()  # the designs table (the per-run table follows)
    assert len(table) >= 4
    assert all(row.startswith("| ") or row.startswith("|---") for row in table)
    text = page.read_text()
    missing = [row for row in table if row not in text]
    assert not missing, f"docs/rl.md lacks rows of {out.name}: {missing}"
