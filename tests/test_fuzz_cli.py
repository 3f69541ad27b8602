"""Property test of the real ``sosmc-gym`` parser: malformed option values never get past it.

Every subcommand's parser (``sosmc_gym.cli.build_parsers``) is fed random argv: each option
with a value gets negative, zero, huge, NaN, inf, empty, non-numeric or random text. The
outcome must be one of two:

- argparse refuses: ``SystemExit(2)`` and exactly one line on stderr, naming the option;
- parsing succeeds and every value lies in the option's documented range (its ``Range``,
  ``SizeType``, choices or non-empty-path type, as ``--help`` shows it).

Any other exception fails. Parse only: no command runs (except ``evaluate`` with fuzzed context files, below).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sosmc_gym.argtypes import Range, SizeType, nonempty_path, nonempty_str  # noqa: E402
from sosmc_gym.cli import COMMANDS, build_parsers  # noqa: E402

PARSER, SUBPARSERS = build_parsers()

#: Options that must be given for a parse to succeed at all.
BASE_ARGV = {"reproduce": ["--out", "r"], "tune": ["--out", "t"], "run-experiment": ["--out", "x"],
             "export": ["sosmc", "--out", "e"]}  # the required arguments


def value_options(sub: argparse.ArgumentParser) -> list[argparse.Action]:
    """The options of ``sub`` that take a value (not flags, not --help)."""
    return [a for a in sub._actions if a.option_strings and a.nargs != 0 and a.default is not argparse.SUPPRESS]


OPTIONS = {name: value_options(sub) for name, sub in SUBPARSERS.items()}

NASTY = ["-1", "0", "-0", "1", "2", "1e400", "-1e400", "1e-400", "nan", "NaN", "inf", "-inf", "", " ", "abc", "1.5",
         "-2.5", "4294967296", "99999999999999999999999", "-99999999999", "0x10", "1_000", "1e3", "640x480", "0x0",
         "99999x99999", "key=value", "learning_rate=abc", "learning_rate=0.001", "n_epochs=0", "batch_size=64",
         "ent_coef=auto", "policy_kwargs={\"net_arch\": [64, 64]}", "cpu", "cuda:0", "bogus", "-", "=", "é", "\n",
         "a\nb", "\0", "sosmc", "ppo"]  # fmt: skip

values = st.one_of(
    st.sampled_from(NASTY),
    st.integers(-(10**12), 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=6),
)


@st.composite
def argvs(draw: st.DrawFn) -> tuple[str, list[str], list[argparse.Action]]:
    command = draw(st.sampled_from(sorted(COMMANDS)))
    chosen = draw(st.lists(st.sampled_from(OPTIONS[command]), min_size=1, max_size=3))
    argv = [command, *BASE_ARGV.get(command, [])]
    for action in chosen:
        flag = draw(st.sampled_from(action.option_strings))
        if action.nargs in (None, "?") and draw(st.booleans()):
            argv.append(f"{flag}={draw(values)}")
            continue
        n = {None: 1, "?": 1, "+": draw(st.integers(1, 3))}.get(action.nargs, action.nargs)
        argv += [flag, *(draw(values) for _ in range(n))]
    return command, argv, chosen


def check_value(action: argparse.Action, value: object) -> None:
    """``value`` (one element of a parsed option) is inside what the option documents."""
    if action.choices is not None:
        assert value in action.choices, (action.option_strings, value)
    kind = action.type
    assert kind not in (int, float), f"{action.option_strings}: a bare {kind.__name__} documents no range"
    if isinstance(kind, (Range, SizeType)):
        assert value in kind, (action.option_strings, value, kind.describe())
        if isinstance(value, float):
            assert math.isfinite(value)
    elif kind is nonempty_path:
        assert isinstance(value, Path)
        assert str(value).strip()
        assert "\0" not in str(value)
    elif kind is nonempty_str:
        assert isinstance(value, str)
        assert value.strip()
    elif callable(kind):  # a validating type (--set, --grid, --device): the value passes it again
        kind(value)


def parse(argv: list[str]) -> tuple[argparse.Namespace | None, int | None, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return PARSER.parse_args(argv), None, err.getvalue()
        except SystemExit as exc:
            return None, exc.code, err.getvalue()


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(argvs())
def test_malformed_values_are_refused_in_one_line_or_parsed_in_range(case):
    command, argv, chosen = case
    args, code, err = parse(argv)
    if args is None:
        assert code == 2, (argv, code, err)
        assert err.endswith("\n"), (argv, err)
        assert err.count("\n") == 1, (argv, err)  # one line, no usage block
        assert f"sosmc-gym {command}: error:" in err or "sosmc-gym: error:" in err, err
        return
    assert args.command == command
    for action in chosen:
        value = getattr(args, action.dest)
        if value is None or value == action.default:
            continue
        for item in value if isinstance(value, list) else [value]:  # nargs and append options give lists
            check_value(action, item)


def _boundary_cases() -> list[tuple[str, argparse.Action, str, bool]]:
    """(command, option, value text, accepted?) at and just beyond every Range's bounds."""
    cases = []
    for command, actions in OPTIONS.items():
        for a in actions:
            r = a.type
            if not isinstance(r, Range):
                continue
            if r.kind is int:
                cases += [(command, a, str(r.lo), True), (command, a, str(r.hi), True)]
                cases += [(command, a, str(v), v in r.special) for v in (r.lo - 1, r.hi + 1)]
            else:
                cases += [(command, a, repr(r.lo), not r.lo_open), (command, a, repr(r.hi), not r.hi_open)]
                cases += [(command, a, repr(math.nextafter(r.lo, -math.inf)), False),
                          (command, a, repr(math.nextafter(r.hi, math.inf)), False),
                          (command, a, "nan", False), (command, a, "inf", False)]  # fmt: skip
    return cases


BOUNDARY = _boundary_cases()


@pytest.mark.parametrize(("command", "action", "text", "ok"), BOUNDARY,
                         ids=[f"{c}{a.option_strings[0]}={t}" for c, a, t, _ in BOUNDARY])  # fmt: skip
def test_every_range_holds_exactly_at_its_documented_bounds(command, action, text, ok):
    flag = action.option_strings[0]
    if action.nargs is None:
        given_ = [f"{flag}={text}"]  # "--opt -1e-5" would read as two options: only plain negative numbers pass
    else:
        given_ = [flag, *[text] * (action.nargs if isinstance(action.nargs, int) else 1)]
    args, code, err = parse([command, *BASE_ARGV.get(command, []), *given_])
    if ok:
        assert args is not None, err
        return
    assert code == 2
    assert err.count("\n") == 1
    assert flag in err
    if action.nargs is None or not text.startswith("-"):
        assert action.type.describe() in err  # the message states the valid range


def test_every_number_option_is_range_checked():
    """No option parses a number with a bare int/float (nor takes a numeric default without a Range)."""
    bare = []
    for command, actions in OPTIONS.items():
        for a in actions:
            numeric_default = isinstance(a.default, (int, float)) and not isinstance(a.default, bool)
            if a.type in (int, float) or (numeric_default and a.choices is None and not isinstance(a.type, Range)):
                bare.append(f"{command} {a.option_strings[0]}")
    assert not bare, bare
    assert len(BOUNDARY) > 100  # the ranges above are really there


def test_every_output_path_refuses_the_empty_string():
    paths = [(c, a) for c, actions in OPTIONS.items() for a in actions
             if {"--out", "--save-to", "--resume", "--storage"} & set(a.option_strings)]  # fmt: skip
    assert {c for c, _ in paths} == {"leaderboard", "reproduce", "plot", "video", "train", "sweep", "atlas", "tune",
                                  "export", "run-experiment"}
    for command, a in paths:
        _, code, err = parse([command, *BASE_ARGV.get(command, []), f"{a.option_strings[0]}="])
        assert code == 2, (command, a.option_strings)
        assert "must not be empty" in err


# ----------------------------------------------------------------------------------------------------------
# every command that takes a context, given a context file with any feature at any value (issue 30)
# ----------------------------------------------------------------------------------------------------------

#: The commands with a ``--context FILE.json`` option (the test below checks that this is all of them).
CONTEXT_COMMANDS = ("atlas", "evaluate", "leaderboard", "plant-server", "reproduce", "run-experiment", "sweep", "train")

#: Feature values from -1e300 to 1e300: 0, tiny, huge, the edges of the ranges, NaN and inf (JSON NaN,
#: Infinity), integers of hundreds of digits, and what is not a number at all.
EXTREMES = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 5e-324, -5e-324, 1e-300, 1e-9, 1e-3, 100.0, 1e3, 1e4, 1e5, 1e12, 1e154,
            -1e154, 1e300, -1e300, math.nan, math.inf, -math.inf, 10**400, -(10**400), 3, -2, True, None, "1",
            [1.0]]  # fmt: skip
FEATURE_VALUES = st.one_of(st.sampled_from(EXTREMES), st.floats(-1e300, 1e300), st.floats(-3.0, 3.0),
                           st.integers(-(10**6), 10**6))  # fmt: skip


def _context_names() -> dict[str, list[str]]:
    from sosmc_gym.sim.context import PATH_KINDS, feature_names

    return {kind: [n for n in feature_names(kind) if n != "path.kind"] for kind in PATH_KINDS}


CONTEXT_NAMES = _context_names()


@st.composite
def context_documents(draw: st.DrawFn) -> tuple[str, dict]:
    """A context file's JSON: the defaults of a path kind with one to three features at any value."""
    from sosmc_gym.sim.context import Context

    kind = draw(st.sampled_from(sorted(CONTEXT_NAMES)))
    doc = Context().replace(**{"path.kind": kind}).to_dict()
    for name in draw(st.lists(st.sampled_from(CONTEXT_NAMES[kind]), min_size=1, max_size=3, unique=True)):
        doc[name] = draw(FEATURE_VALUES)
    return json.dumps(doc), doc


def test_the_context_commands_are_all_the_commands_with_a_context_option():
    have = {name for name, sub in SUBPARSERS.items() for a in sub._actions if "--context" in a.option_strings}
    assert have == set(CONTEXT_COMMANDS)


def _read_in_command(command: str, path: Path) -> tuple[bool, str]:
    """How ``command --context path`` reads the file: (accepted, the one error line or "")."""
    if command == "leaderboard":  # the file is read in run(): context_scenarios, before anything else
        from sosmc_gym.commands.leaderboard import context_scenarios

        try:
            context_scenarios([path])
        except ValueError as exc:
            return False, f"sosmc-gym leaderboard: error: {exc}\n"
        return True, ""
    args, code, err = parse([command, *BASE_ARGV.get(command, []), "--context", str(path)])
    if args is None:
        assert code == 2, (command, code, err)
        return False, err
    assert args.context is not None
    return True, err


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])  # fmt: skip
@given(case=context_documents())
def test_every_context_command_takes_any_context_file_or_refuses_it_in_one_line(tmp_path_factory, case):
    from sosmc_gym.errors import SosmcError
    from sosmc_gym.sim.context import read_context_file

    text, _ = case
    path = tmp_path_factory.mktemp("ctx") / "task.json"
    path.write_text(text, encoding="utf-8")
    message = ""
    try:
        read_context_file(path)
    except SosmcError as exc:
        message = str(exc)
    valid = not message
    assert "\n" not in message, message
    for command in CONTEXT_COMMANDS:
        accepted, err = _read_in_command(command, path)
        assert accepted == valid, (command, text, err)
        if not accepted:
            assert err.endswith("\n"), (command, err)
            assert err.count("\n") == 1, (command, err)  # one line, no traceback
            assert "task.json" in err, (command, err)


@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])  # fmt: skip
@given(case=context_documents())
def test_evaluate_runs_any_valid_context_file_or_exits_2_in_one_line(tmp_path_factory, case):
    """The whole command, in-process: exit 0 (the episode ran, diverged or not) or 2 with one line."""
    from sosmc_gym.cli import main
    from sosmc_gym.sim.context import Context

    text, doc = case
    try:
        steps = Context.from_dict(doc).n_steps
    except (ValueError, TypeError):
        steps = 0
    if steps > 4000:  # a valid but long episode: the read is what is fuzzed, not the simulator's speed
        return
    path = tmp_path_factory.mktemp("ctx") / "task.json"
    path.write_text(text, encoding="utf-8")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["evaluate", "--context", str(path), "--controller", "sosmc", "--json"])
    assert code in (0, 2), (code, text, err.getvalue())
    if code == 2:
        assert err.getvalue().count("\n") == 1, err.getvalue()
    else:
        assert json.loads(out.getvalue())


def _doc_with(features: dict) -> str:
    from sosmc_gym.sim.context import Context

    doc = Context().to_dict()
    if features.get("path.kind") == "lissajous":
        doc = Context().replace(**{"path.kind": "lissajous"}).to_dict()
    doc.update(features)
    return json.dumps(doc)


#: The files of issue 30 that gave a traceback (overflow), or a degenerate task that was ranked.
ISSUE_FILES = {
    "x_c_1e154": _doc_with({"path.x_c": 1e154}),
    "w_x_1e154": _doc_with({"path.kind": "lissajous", "path.w_x": 1e154}),
    "a_x_1e200": _doc_with({"path.kind": "lissajous", "path.a_x": 1e200}),
    "phase_1e300": _doc_with({"path.phase": 1e300}),
    "u_max_1e300": _doc_with({"u_max.phi": 1e300}),
    "half_revolution": _doc_with({"n_revolutions": 0.5}),
    "two_samples": _doc_with({"Ts": 1.0}),
    "point": _doc_with({"path.radius": 1e-300}),
    "int_5000_digits": _doc_with({"theta1": 1.5}).replace('"theta1": 1.5', '"theta1": ' + "9" * 5000),
    "nested": "[" * 100_000 + "]" * 100_000,
    "version_true": _doc_with({"context_version": True}),
}


@pytest.mark.parametrize("command", CONTEXT_COMMANDS)
@pytest.mark.parametrize("name", list(ISSUE_FILES))
def test_the_issue_context_files_are_refused_in_one_line(tmp_path, command, name):
    path = tmp_path / "task.json"
    path.write_text(ISSUE_FILES[name], encoding="utf-8")
    accepted, err = _read_in_command(command, path)
    assert not accepted
    assert err.count("\n") == 1, err
    assert "task.json" in err
