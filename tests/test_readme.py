"""The README's examples run as printed: its Python example (in a folder laid out as the checkout,
with the FMUs built) prints what the README says and writes only its outputs under out/; every
`clutch-fmu` and `cosim` command it shows names a subcommand and options that exist."""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys

import pytest

from clutch_fmu import cli
from cosim import cli as cosim_cli

from conftest import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")
PARSERS = {"clutch-fmu": cli.build_parser, "cosim": cosim_cli.build_parser}


def python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", README, re.M | re.S)


def test_the_python_example_runs_as_printed(tmp_path, fmu_dir):
    (code,) = python_blocks()
    claim = re.search(r"It prints `(.+?)` and `(.+?)`, and\s+writes `(.+?)` \(with its units in\s+`(.+?)`\) "
                      r"and `(.+?)`", README)
    assert claim, "the README says what the example prints and writes"
    printed, written = list(claim.group(1, 2)), list(claim.group(3, 4, 5))
    shutil.copytree(ROOT / "models", tmp_path / "models")  # the checkout, after `clutch-fmu build`
    (tmp_path / "fmus").symlink_to(fmu_dir)
    (tmp_path / "example.py").write_text(code, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    result = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, env=env, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == printed
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")
                  if tmp_path / "models" not in p.parents) == sorted(
        ["example.py", "fmus", "models", "out", *written])
    rows = (tmp_path / "out" / "loop.csv").read_text().splitlines()
    assert rows[0] == "time,position,u" and len(rows) == 1 + 1251
    assert (tmp_path / "out" / "loop.png").stat().st_size > 10_000


def code_commands() -> list[str]:
    """Every `clutch-fmu ...` or `cosim ...` line of the README's indented code blocks, continuation
    lines joined, trailing comments dropped, the `.venv/bin/` prefix removed."""
    text = README.replace("\\\n", " ")
    commands = []
    for line in text.splitlines():
        line = line.strip()
        for program in PARSERS:
            prefix = f".venv/bin/{program} "
            if line.startswith(prefix):
                commands.append(program + " " + line[len(prefix):].split("  #")[0].strip())
            elif prefix in line:  # after a `&&`
                commands.append(program + " " + line.split(prefix, 1)[1].split("&&")[0].strip())
    return commands


@pytest.mark.parametrize("command", code_commands())
def test_every_command_in_a_code_block_parses(command):
    program, *argv = shlex.split(command)
    try:
        PARSERS[program]().parse_args(argv)
    except SystemExit as exc:
        pytest.fail(f"`{command}` does not parse (exit {exc.code})")


def options_of(parser: argparse.ArgumentParser) -> tuple[set[str], dict[str, set[str]]]:
    """(the global options, subcommand -> its options)."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    own = {o for a in parser._actions for o in a.option_strings}
    return own, {name: {o for a in p._actions for o in a.option_strings} for name, p in sub.choices.items()}


def inline_commands() -> list[str]:
    spans = (" ".join(s.split()) for s in re.findall(r"`([^`]+)`", README.replace("```", "")))
    return sorted({s for s in spans if s.split()[0] in PARSERS and len(s.split()) > 1})


@pytest.mark.parametrize("span", inline_commands())
def test_every_inline_command_names_options_that_exist(span):
    program, *tokens = span.split()
    own, subcommands = options_of(PARSERS[program]())
    named = [t for t in tokens if t in subcommands]
    allowed = own | (subcommands[named[0]] if named else set())
    if not named:  # only global options and placeholders: `clutch-fmu --models DIR COMMAND ...`
        assert all(t.startswith("-") or t.isupper() or t in {"X.Y.Z", "..."} for t in tokens), span
    used = {m for t in tokens for m in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", t)}
    assert used <= allowed, f"`{span}`: {sorted(used - allowed)} not options of {program} {named[:1]}"


def test_the_readme_shows_the_commands_the_package_installs():
    assert code_commands() and inline_commands()
    assert "python -m cosim" not in README  # the console script: `cosim run ...`
    assert "CLUTCH_FMU_MODELS" in README and "--models DIR" in README
