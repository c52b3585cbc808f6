"""The README, checked line by line: its code blocks run, and print what it says they print.

The python block runs as written (slow: 10,000 states) and, in the default run, with the first
256 of its states, which are the rows every quoted number comes from (``x0[:256]``: a seeded
generator fills rows in order). Each expression statement with a number in its trailing
comment is compared with that number at the digits quoted. The shell example with its ``# ->``
line runs and its line is compared; every option in the command synopses exists.
"""

import ast
import contextlib
import io
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from stabjax.cli import main

README = (Path(__file__).parent.parent / "README.md").read_text()
QUOTED = re.compile(r"\s*([-+]?\d+\.?\d*(?:e[-+]?\d+)?)\b")  # a number opening a comment


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README, re.S)


def indented_blocks():
    """The README's indented (shell) blocks, continuation lines joined."""
    blocks, current = [], []
    for line in README.splitlines() + [""]:
        if line.startswith("    "):
            current.append(line[4:])
        elif current:
            blocks.append("\n".join(current).replace("\\\n", " "))
            current = []
    return blocks


def run_python_block(source):
    """Run ``source``; returns ``[(value, quoted number as text)]`` for each expression statement
    whose last line carries a number in its comment."""
    lines = source.splitlines()
    namespace, checked = {}, []
    for statement in ast.parse(source).body:
        code = compile(ast.Module([statement], []), "README.md", "exec")
        if isinstance(statement, ast.Expr):
            value = eval(compile(ast.Expression(statement.value), "README.md", "eval"), namespace)
            comment = lines[statement.end_lineno - 1].partition("#")[2]
            quoted = QUOTED.match(comment) if comment else None
            if quoted:
                checked.append((value, quoted.group(1)))
        else:
            with contextlib.redirect_stdout(io.StringIO()):
                exec(code, namespace)
    return checked


def assert_quoted(value, quoted):
    digits = len(quoted.partition(".")[2]) if "." in quoted else 0
    assert round(float(np.asarray(value)), digits) == float(quoted), (float(np.asarray(value)), quoted)


def test_the_readme_has_the_blocks_this_file_checks():
    assert len(python_blocks()) == 1
    assert any("# ->" in block for block in indented_blocks())


def test_python_block_first_256_states_print_the_quoted_numbers():
    (block,) = python_blocks()
    assert "size=(10_000, 3)" in block
    checked = run_python_block(block.replace("size=(10_000, 3)", "size=(256, 3)"))
    assert checked, "no quoted number found"
    for value, quoted in checked:
        assert_quoted(value, quoted)


@pytest.mark.slow
def test_python_block_as_written():
    (block,) = python_blocks()
    for value, quoted in run_python_block(block):
        assert_quoted(value, quoted)


def test_the_simulate_example_prints_its_arrow_line():
    (block,) = [b for b in indented_blocks() if "# ->" in b]
    command, _, said = block.partition("# ->")
    args = shlex.split(command.strip())
    assert args[0] == "stabjax"
    result = CliRunner().invoke(main, args[1:])
    assert result.exit_code == 0, result.output
    header, row = [line.split() for line in result.output.splitlines()[1:3]]
    table = dict(zip(header, row, strict=True))
    expected = dict(re.findall(r"(status|settling_time|certified) (\S+?)(?:,|\s|$)", said))
    assert expected.keys() == {"status", "settling_time", "certified"}
    assert table["status"] == expected["status"]
    assert table["settling_time"] == expected["settling_time"]
    assert table["certified"] == expected["certified"]
    assert "rho_bar(t1)" in header  # the column is the settling norm, as the README's parenthesis says


def test_every_option_of_the_synopses_exists():
    synopses = [line for block in indented_blocks() for line in block.splitlines() if line.startswith("stabjax ")]
    assert len(synopses) >= 6
    for line in synopses:
        words = line.split("#")[0].split()
        helptext = CliRunner().invoke(main, [words[1], "--help"]).output
        for option in re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", " ".join(words[2:])):
            assert option in helptext, (line, option)
