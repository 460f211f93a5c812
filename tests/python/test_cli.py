"""The command-line frame: every command plugs into one parser, shares one spelling of its flags,
reads its defaults from the settings that own them, and turns bad input into one line and exit 2."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sgbot.cli.common import default_of
from sgbot.cli.main import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[2]
# Subprocesses run the package the tests run (the installed one, or the tree when PYTHONPATH names it):
# the source tree alone has no compiled extension, which `sgbot train` needs.
ENV = dict(os.environ)


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, parser) of every leaf parser below ``parser``."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for action in subs:
        for name, p in action.choices.items():
            yield from _parsers(p, (*path, name))


@pytest.fixture(scope="module")
def leaves():
    return dict(_parsers(build_parser()))


def _options(p: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in p._actions for s in a.option_strings}


def test_help_lists_every_command_and_imports_none_of_them():
    code = (
        "import sys; from sgbot.cli.main import build_parser; build_parser([]).format_help(); "
        "print(sorted(m for m in sys.modules if m.startswith('sgbot.cli.') or m.split('.')[0] in "
        "('torch', 'pybullet', 'matplotlib')))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "['sgbot.cli.common', 'sgbot.cli.main']"
    r = subprocess.run(
        [sys.executable, "-m", "sgbot", "--help"], capture_output=True, text=True, env=ENV, timeout=60
    )
    assert r.returncode == 0 and all(name in r.stdout for name in COMMANDS)


# Runs `sgbot ARGV` in a fresh interpreter and fails if torch or the compiled core got loaded.
_LIGHT = (
    "import runpy, sys\n"
    "sys.argv = ['sgbot', *sys.argv[1:]]\n"
    "try:\n"
    "    runpy.run_module('sgbot', run_name='__main__')\n"
    "except SystemExit as exc:\n"
    "    assert not exc.code, exc.code\n"
    "heavy = [m for m in ('torch', 'sgbot._core') if m in sys.modules]\n"
    "assert not heavy, f'loaded {heavy}'\n"
)
# Commands whose help shows defaults owned by modules that load torch or the core when imported.
_HEAVY_HELP = {
    "core-demo": "sgbot.native.match (match's seeds, num_threads) loads sgbot._core when imported",
}
_LIGHT_RUNS = [
    pytest.param(
        [name, "--help"],
        id=name,
        marks=[pytest.mark.xfail(strict=True, reason=_HEAVY_HELP[name])] if name in _HEAVY_HELP else [],
    )
    for name in COMMANDS
] + [
    pytest.param(["report", str(ROOT / "tests/data/evaluation/results"), "--out", "{tmp}/r.md"], id="report")
]


@pytest.mark.parametrize("argv", _LIGHT_RUNS)
def test_help_and_report_load_neither_torch_nor_the_core(argv, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r = subprocess.run(
        [sys.executable, "-c", _LIGHT, *argv], capture_output=True, text=True, env=ENV, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]


def test_every_command_builds_and_renders_its_help(leaves):
    assert {path[0] for path in leaves} == set(COMMANDS)
    for path, p in leaves.items():
        text = p.format_help()
        assert text.startswith(f"usage: sgbot {' '.join(path)}"), path
        assert callable(p.get_default("func")), path


def test_shared_flags_have_one_spelling_and_one_meaning(leaves):
    for path, p in leaves.items():
        opts = _options(p)
        assert "--jobs" not in opts, path
        for flag in ("--seed", "--workers", "--threads"):
            if flag in opts:
                assert opts[flag].type is int and opts[flag].metavar in (None, "N"), (path, flag)
        if "--no-progress" in opts:  # every command with a progress bar takes both
            assert "--quiet" in opts, path
        if "--out" in opts:
            assert opts["--out"].dest == "out", path
    assert _options(leaves[("train", "all")])["--workers"].choices == (1, 2)


def test_defaults_come_from_the_settings_that_own_them(leaves):
    from sgbot.data import GenerationConfig
    from sgbot.evaluation import METHODS, EvaluationSettings
    from sgbot.execute import DEFAULT_EXECUTOR, EXECUTORS, ExecutionConfig, OracleExecutor

    def defaults(*path):
        p = leaves[path]
        return {a.dest: a.default for a in p._actions}

    demo = defaults("demo")
    assert demo["max_moves"] == ExecutionConfig().max_moves
    assert demo["lift"] == OracleExecutor().lift and demo["executor"] == DEFAULT_EXECUTOR
    ev = defaults("evaluate")
    settings = EvaluationSettings(method=METHODS[0])
    for name in ("executor", "first_observation", "lift", "max_moves"):
        assert ev[name] == getattr(settings, name), name
    gen = defaults("dataset", "generate")
    config = GenerationConfig()
    for name in ("seed", "scenes", "test", "width", "height", "views", "points", "commonsense_fraction"):
        assert gen[name] == getattr(config, name), name
    assert gen["fov"] == config.fov_y
    for path in (("demo",), ("rearrange",), ("evaluate",)):
        assert _options(leaves[path])["--executor"].choices == tuple(EXECUTORS), path
    assert all(m in _options(leaves[("evaluate",)])["--method"].help for m in METHODS)
    assert "(default 40)" in leaves[("evaluate",)].format_help().replace("\n", " ")


def test_default_of_reads_dataclasses_and_signatures():
    from sgbot.execute import ExecutionConfig, OracleExecutor

    assert default_of(ExecutionConfig, "max_moves") == ExecutionConfig().max_moves
    assert default_of(OracleExecutor, "lift") == OracleExecutor().lift
    with pytest.raises(LookupError, match="no field"):
        default_of(ExecutionConfig, "nonsense")
    with pytest.raises(LookupError, match="no parameter"):
        default_of(default_of, "owner")


BAD_INPUT = [
    (["graph", "check", "/nonexistent/g.json"], "sgbot graph check", "FILE: cannot read"),
    (
        ["graph", "solve", "/nonexistent/g.json", "--sizes", "s.json"],
        "sgbot graph solve",
        "FILE: cannot read",
    ),
    (["core-demo", "--cases", "0"], "sgbot core-demo", "--cases"),
    (["train", "benchmark", "--steps", "0"], "sgbot train benchmark", "--steps"),
    (["dataset", "info", "/nonexistent"], "sgbot dataset info", "nonexistent"),
    (["report", "/nonexistent"], "sgbot report", "nonexistent"),
    (["train", "atlas", "--out", "{tmp}/m"], "sgbot train atlas", "--data"),
    (
        ["train", "atlas", "--toy", "2", "--threads", "0", "--out", "{tmp}/m"],
        "sgbot train atlas",
        "--threads",
    ),
    (["imagine", "--scene", "{tmp}", "--out", "{tmp}/i"], "sgbot imagine", "scene.json"),
    (["rearrange", "--data", "{tmp}", "--scene", "s"], "sgbot rearrange", "manifest"),
    (
        ["evaluate", "--data", "{tmp}", "--method", "oracle-goal", "--out", "{tmp}/r"],
        "sgbot evaluate",
        "data",
    ),
    (
        ["evaluate", "--data", "{tmp}", "--method", "nonsense", "--out", "{tmp}/r"],
        "sgbot evaluate",
        "nonsense",
    ),
    (["ambiguity", "--data", "{tmp}", "--out", "{tmp}/a.json"], "sgbot ambiguity", "manifest"),
    (["baseline-train", "structformer", "--data", "{tmp}/none"], "sgbot baseline-train structformer", "none"),
    (
        ["demo", "--out", "{tmp}/d", "--goal-source", "imagination", "--weights", "{tmp}/none", "--quiet"],
        "sgbot demo",
        "none",
    ),
]


@pytest.mark.parametrize("argv, prog, word", BAD_INPUT, ids=[" ".join(a[:2]) for a, _, _ in BAD_INPUT])
def test_bad_input_is_one_line_and_exit_2(argv, prog, word, tmp_path, capsys):
    code = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: ") and word in lines[0], err
    assert "Traceback" not in err


def test_bad_arguments_are_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["demo", "--seed", "abc"])
    assert info.value.code == 2
    assert capsys.readouterr().err == "sgbot demo: error: argument --seed: invalid int value: 'abc'\n"
    with pytest.raises(SystemExit):
        main(["nonsense"])
    assert capsys.readouterr().err.startswith("sgbot: error: argument COMMAND: invalid choice: 'nonsense'")


def test_python_dash_m_bad_input_in_a_subprocess(tmp_path):
    for argv, prog in (
        (
            ["graph", "draw", str(tmp_path / "none.json"), "--png", str(tmp_path / "g.png")],
            "sgbot graph draw",
        ),
        (["dataset", "show", str(tmp_path), "0", "--out", str(tmp_path / "s.png")], "sgbot dataset show"),
        (["train", "all", "--epochs", "2", "--toy", "2"], "sgbot train all"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "sgbot", *argv], capture_output=True, text=True, env=ENV, timeout=120
        )
        lines = [line for line in r.stderr.splitlines() if "pybullet build time" not in line]
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), r.stderr
        assert "Traceback" not in r.stderr
