"""docs/contexts.md shows what the code does: its feature tables and its error messages are generated from it.

The page has three generated blocks, each between ``<!-- BEGIN name -->`` and ``<!-- END name -->``:

- ``features``: every row of :data:`sosmc_gym.sim.context.FEATURES` (name, symbol, unit, default, valid range,
  meaning, how it enters the equations), the path features in one table per path kind;
- ``derived``: every :data:`~sosmc_gym.sim.context.DERIVED_FEATURES` entry with its value at ``Context()``;
- ``errors``: each validation example of :data:`ERROR_EXAMPLES` with the message the code raises now.

The tests fail when the page and the code disagree; ``python tests/test_context_docs.py`` rewrites the blocks.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from sosmc_gym.sim.context import (
    DERIVED_FEATURES,
    FEATURES,
    PATH_KINDS,
    Choice,
    Context,
    ContextSpace,
    LogUniform,
    Uniform,
)

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "contexts.md"

# ----------------------------------------------------------------------------------------------------------
# the generators
# ----------------------------------------------------------------------------------------------------------

_ESCAPE = {"\\": "\\\\", "|": "\\|", "*": "\\*", "_": "\\_", "[": "\\[", "]": "\\]", "<": "&lt;", "`": "\\`"}


def _text(s: str) -> str:
    """A table cell of plain text: Markdown's special characters escaped."""
    return "".join(_ESCAPE.get(c, c) for c in str(s))


def _code(s: Any) -> str:
    """A table cell as a code span (the value's repr for non-strings; pipes escaped for the table)."""
    return "`" + (s if isinstance(s, str) else repr(s)).replace("|", "\\|") + "`"


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


_HEADER = ("Feature", "Symbol", "Unit", "Default", "Valid", "Meaning", "How it enters")


def _row(name: str, f: Any) -> tuple[str, ...]:
    default = _code(f.default) if f.default != "-" else "-"
    return (_code(name), _code(f.symbol), _text(f.unit), default, _text(f.valid), _text(f.meaning), _text(f.enters))


def features_block() -> str:
    """The feature tables: the features of every context, then one table of path features per path kind."""
    common = [_row(name, f) for name, f in FEATURES.items() if f.path_kind is None]
    parts = [_table(_HEADER, common)]
    for kind in PATH_KINDS:
        rows = [_row(name.split("@")[0], f) for name, f in FEATURES.items() if f.path_kind == kind]
        parts.append(f"Path features of `path.kind = {kind!r}`:\n\n" + _table(_HEADER, rows))
    return "\n\n".join(parts)


def derived_block() -> str:
    """The derived features: symbol, unit, value at ``Context()``, meaning, the stored features they set."""
    ctx = Context()
    rows = []
    for name, d in DERIVED_FEATURES.items():
        sets = d.sets_prefix + "*" if d.sets_prefix.endswith(".") else d.sets_prefix
        rows.append((_code(name), _code(d.symbol), _text(d.unit), _code(d.get(ctx)), _text(d.meaning), _code(sets)))
    return _table(("Feature", "Symbol", "Unit", "At `Context()`", "Meaning", "Sets"), rows)


def _replace(features: dict[str, Any]) -> tuple[str, Callable[[], Any]]:
    return f"Context().replace(**{features!r})", lambda: Context().replace(**features)


def _construct(kwargs: dict[str, Any]) -> tuple[str, Callable[[], Any]]:
    args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    return f"Context({args})", lambda: Context(**kwargs)


def _space(ranges: dict[str, Any], n: int | None = None) -> tuple[str, Callable[[], Any]]:
    text = f"ContextSpace({ranges!r})" + ("" if n is None else f".sample({n}, seed=0)")
    return text, (lambda: ContextSpace(ranges)) if n is None else (lambda: ContextSpace(ranges).sample(n, seed=0))


def _from_json(doc: str) -> tuple[str, Callable[[], Any]]:
    return f"Context.from_json({doc!r})", lambda: Context.from_json(doc)


#: One example per validation rule: (what it shows, (the call as text, the call), a word its message must name).
ERROR_EXAMPLES: list[tuple[str, tuple[str, Callable[[], Any]], str]] = [
    ("a negative mass", _construct({"theta1": -1.0}), "theta1=-1.0"),
    ("a zero inductance (time constant)", _replace({"motor_r.L": 0.0}), "motor_r.L=0.0"),
    ("a negative derived time constant", _replace({"motor_phi.tau_e": -0.001}), "motor_phi.tau_e=-0.001"),
    ("an inertia that is not positive over the path", _replace({"theta3": 0.5}), "theta3=0.5"),
    ("a path through the rotation axis", _replace({"path.x_c": 0.25}), "path.x_c=0.25"),
    ("an initial offset onto the axis", _replace({"path.x_c": 0.2, "path.radius": 0.05, "dq0.r": -0.25}),
     "dq0.r=-0.25"),
    ("a delay longer than the episode", _replace({"delay": 400}), "delay=400"),
    ("a negative delay", _replace({"delay": -1}), "delay=-1"),
    ("a delay that is not a whole number", _replace({"delay": 1.5}), "delay=1.5"),
    ("a wrong circle direction", _replace({"path.direction": 0}), "path.direction=0"),
    ("a feature of another path kind", _replace({"path.width": 0.1}), "'path.width'"),
    ("an unknown feature", _replace({"motor_r.Lx": 0.004}), "'motor_r.Lx'"),
    ("a feature of both motors without its group", _replace({"tau_e": 0.004}), "'motor.tau_e'"),
    ("a value outside the physical range (the actuator limit off)", _replace({"u_max.phi": 1e300}), "u_max.phi=1e+300"),
    ("a phase that swamps the angle", _replace({"path.phase": 1e300}), "phase=1e+300"),
    ("too few samples per revolution", _replace({"Ts": 0.5}), "Ts=0.5"),
    ("a path that is a point", _replace({"path.kind": "lissajous", "path.a_x": 0.0, "path.a_y": 0.0}), "point"),
    ("a derived feature with the features it sets", _replace({"alpha": 0.5, "theta_hat0.theta1": 3.0}),
     "theta_hat0.theta1"),
    ("an episode that is too long", _replace({"n_revolutions": 1e9}), "n_revolutions=1000000000.0"),
    ("a continuous range for an int feature", _space({"delay": Uniform(0.0, 2.0)}), "delay"),
    ("an invalid draw (no resampling)", _space({"theta2": Uniform(4.0, 60.0), "payload": Uniform(0.0, 200.0)}, 5),
     "theta2"),
    ("a context of another format version", _from_json('{"context_version": 2}'), "context_version 2"),
]  # fmt: skip


def _raised(call: Callable[[], Any]) -> BaseException:
    try:
        call()
    except (ValueError, TypeError) as e:
        return e
    raise AssertionError("the example raised nothing")


def errors_block() -> str:
    """Each example with the exception it raises now, as console sessions."""
    parts = []
    for what, (text, call), _ in ERROR_EXAMPLES:
        e = _raised(call)
        parts.append(f"{what[0].upper()}{what[1:]}:\n\n```pycon\n>>> {text}\n{type(e).__name__}: {e}\n```")
    return "\n\n".join(parts)


BLOCKS: dict[str, Callable[[], str]] = {"features": features_block, "derived": derived_block, "errors": errors_block}


def _span(name: str) -> re.Pattern[str]:
    return re.compile(rf"(<!-- BEGIN {name} [^>]*-->\n)(.*?)(\n<!-- END {name} -->)", re.S)


def page_block(page: str, name: str) -> str:
    m = _span(name).search(page)
    assert m, f"docs/contexts.md lacks the generated block {name!r} (<!-- BEGIN {name} ... --> ... <!-- END {name} -->)"
    return m.group(2)


def rewrite(page: str) -> str:
    """``page`` with every generated block replaced by the generator's output."""
    for name, make in BLOCKS.items():
        page_block(page, name)
        page = _span(name).sub(lambda m, make=make: m.group(1) + make() + m.group(3), page)
    return page


# ----------------------------------------------------------------------------------------------------------
# the tests
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(BLOCKS))
def test_generated_block_matches_the_code(name):
    page = PAGE.read_text(encoding="utf-8")
    assert page_block(page, name) == BLOCKS[name](), (
        f"docs/contexts.md's {name!r} block differs from the code: run `python tests/test_context_docs.py`"
    )


def test_every_feature_is_on_the_page():
    page = PAGE.read_text(encoding="utf-8")
    block = page_block(page, "features")
    for name, f in FEATURES.items():
        plain = name.split("@")[0]
        assert f"| `{plain}` |" in block, name
        if f.path_kind is not None:
            assert f"`path.kind = {f.path_kind!r}`" in block
    for name in DERIVED_FEATURES:
        assert f"| `{name}` |" in page_block(page, "derived"), name


def test_the_checker_sees_a_stale_table():
    # the comparison is not vacuous: a changed default or a dropped row shows
    block = features_block()
    assert "| `theta1` | `theta1` | kg | `15.51` |" in block
    assert block.replace("`15.51`", "`15.5`", 1) != block
    assert sum(line.startswith("| `") for line in block.splitlines()) == len(FEATURES)


def test_error_examples_are_errors_naming_the_problem():
    for what, (_, call), name in ERROR_EXAMPLES:
        assert name in str(_raised(call)), what


def test_escaping_of_table_cells():
    assert _text("a_b * c | d [e] <f>") == "a\\_b \\* c \\| d \\[e\\] &lt;f>"
    assert _code("x|y") == "`x\\|y`"
    assert _code(0.001) == "`0.001`"


def test_distributions_are_documented_by_name():
    page = PAGE.read_text(encoding="utf-8")
    for cls in (Uniform, LogUniform, Choice, ContextSpace):
        assert cls.__name__ in page


if __name__ == "__main__":
    PAGE.write_text(rewrite(PAGE.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"rewrote the generated blocks of {PAGE}", file=sys.stderr)
