"""The code examples in README.md and docs/*.md run, and the values they show are what the code prints.

The markdown is parsed at collection time; nothing here copies an example.

Python examples (fences tagged ``python``)
    All python blocks of one file run in order in one fresh namespace (a block
    may use names from an earlier block of its file), in a temporary working
    directory, with stdout captured. A block that raises fails its test with the
    traceback (line numbers are those of the markdown file). Blocks that show no
    value (e.g. README's stiff-integrator example) are run too, so they must at
    least not raise.

    A shown value is a trailing comment on a ``print(...)`` statement::

        print(result.t)                 # [ 0.  2.  5. 25.]
        print(x.phi.shape)              # (4, 20, 10)   (time, z, s)
        print(round(t, 4))              # 3.4894  (paper criterion, nz = 20)
        print(pm.segregation_time(s))   # nan: not segregated by t = 1
        print(exc)                      # numerics.limiter: unknown value ...; choose one of superbee, ...

    * The expected value is the comment's text after ``#`` up to the first run of
      two or more spaces *outside brackets* ``()[]{}``; the rest is an annotation.
      (numpy pads inside its brackets, ``[ 0.  2.  5. 25.]``, so a plain
      "up to two spaces" rule would cut such values.)
    * ``...`` in the value matches any text (doctest's ELLIPSIS), for shortened
      messages.
    * The comment may also be the printed text followed by ``: `` and an
      annotation (``nan: not segregated by t = 1``).
    * The print must run exactly once and print one line, compared after
      stripping trailing whitespace. A commented print that never runs (e.g. in
      an ``except`` that was not entered) fails. Comments on other lines and
      prints without a comment are not compared.
    * A python block written in doctest style (``>>>`` prompts with the output
      below) is run by :mod:`doctest` (ELLIPSIS on) in the file's namespace.

Command-line transcripts (fences tagged ``bash``/``console``/``shell``/``sh`` or untagged)
    A line ``$ polyseg ARGS`` (or ``$ python -m polyseg_mol ARGS``) is run as
    ``polyseg_mol.cli.main(ARGS)`` in a temporary working directory with capsys;
    the lines below it, up to the next ``$`` line or the end of the fence, are
    compared with its stdout lines followed by its stderr lines. Commands of one
    fence run in order in the same directory. ``...`` inside a line matches any
    text; a line that is just ``...`` matches any number of lines. Lines
    starting with ``wall time``, ``compile time`` or ``program cache`` are
    dropped on both sides: they are timings and cache states and change from
    run to run. Every other line is compared,
    including the statistics (mass and partition errors, step and RHS counts),
    which are deterministic for the explicit ``tvd`` method the examples use.
    Fences without a ``$`` line (commands with no shown output) are not run.
"""

from __future__ import annotations

import ast
import builtins
import contextlib
import doctest
import io
import re
import shlex
import sys
import tokenize
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from polyseg_mol import cache as program_cache
from polyseg_mol.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PYTHON_TAGS = {"python", "py", "pycon"}
SHELL_TAGS = {"", "bash", "console", "shell", "sh", "shell-session"}
TIMING_LINE = re.compile(r"(wall time|compile time|program cache)\b")
FENCE = re.compile(r"^```([\w+-]*)[^\n]*\n(.*?)^```[ \t]*$", re.M | re.S)


# -- parsing the markdown -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Block:
    """One fenced code block; ``line`` is the markdown line number of its first code line."""

    name: str
    line: int
    tag: str
    code: str

    @property
    def id(self) -> str:
        return f"{self.name}:{self.line}"

    @property
    def source(self) -> str:
        """The code, padded so that its line numbers are the markdown file's."""
        return "\n" * (self.line - 1) + self.code

    @property
    def is_doctest(self) -> bool:
        return any(line.lstrip().startswith(">>>") for line in self.code.splitlines())


def fenced_blocks(path: Path) -> list[Block]:
    text = path.read_text(encoding="utf-8")
    name = path.relative_to(ROOT).as_posix()
    return [Block(name, text[: m.start(2)].count("\n") + 1, m.group(1).lower(), m.group(2))
            for m in FENCE.finditer(text)]


def python_blocks(path: Path) -> list[Block]:
    return [b for b in fenced_blocks(path) if b.tag in PYTHON_TAGS]


@dataclass(frozen=True)
class Command:
    line: int
    argv: tuple[str, ...]
    expected: tuple[str, ...]


def transcript(block: Block) -> list[Command]:
    """The ``$ command`` lines of a shell block with the output lines shown under each."""
    commands: list[list] = []
    for offset, raw in enumerate(block.code.splitlines()):
        line = raw.rstrip()
        if line.startswith("$ "):
            commands.append([block.line + offset, tuple(shlex.split(line[2:])), []])
        elif commands:
            commands[-1][2].append(line)
    return [Command(line, argv, tuple(expected)) for line, argv, expected in commands]


def transcript_blocks(path: Path) -> list[Block]:
    return [b for b in fenced_blocks(path) if b.tag in SHELL_TAGS and transcript(b)]


def expected_value(comment: str) -> str:
    """The value a ``# comment`` shows: up to the first run of 2+ spaces outside brackets."""
    text = comment.lstrip("#").strip()
    depth = 0
    for i, char in enumerate(text):
        if char in "([{":
            depth += 1
        elif char in ")]}":
            depth = max(depth - 1, 0)
        elif depth == 0 and text.startswith("  ", i):
            return text[:i]
    return text


def _ellipsis_pattern(expected: str) -> str:
    return "[^\n]*".join(map(re.escape, expected.split("...")))


def value_matches(expected: str, actual: str) -> bool:
    """``expected`` (``...`` = any text) is ``actual``, or is ``actual`` followed by ``: annotation``."""
    return re.fullmatch(_ellipsis_pattern(expected), actual) is not None or expected.startswith(actual + ": ")


def expected_prints(block: Block) -> dict[tuple[int, int], str]:
    """``{(first line, last line): expected value}`` for each ``print(...)  # value`` statement."""
    source = block.source
    comments = {tok.start[0]: tok.string for tok in tokenize.generate_tokens(io.StringIO(source).readline)
                if tok.type == tokenize.COMMENT}
    shown = {}
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)
                and isinstance(node.value.func, ast.Name) and node.value.func.id == "print"
                and node.end_lineno in comments):
            shown[(node.lineno, node.end_lineno)] = expected_value(comments[node.end_lineno])
    return shown


# -- running python blocks ------------------------------------------------------------------------------------------
@dataclass
class BlockRun:
    block: Block
    stdout: str = ""
    prints: list[tuple[int | None, str]] = field(default_factory=list)  # (markdown line, text) per print call
    error: str | None = None  # traceback when the block raised
    doctest_report: str | None = None  # doctest's failure report


def _recording_print(filename: str, prints: list):
    """A ``print`` for the examples' namespace that also records the calling line and the text."""

    def doc_print(*args, sep=" ", end="\n", file=None, flush=False):
        if file is not None and file is not sys.stdout:
            builtins.print(*args, sep=sep, end=end, file=file, flush=flush)
            return
        buf = io.StringIO()
        builtins.print(*args, sep=sep, end=end, file=buf)
        caller = sys._getframe(1)
        prints.append((caller.f_lineno if caller.f_code.co_filename == filename else None, buf.getvalue()))
        sys.stdout.write(buf.getvalue())

    return doc_print


def run_python_blocks(blocks: list[Block]) -> dict[Block, BlockRun]:
    """Run ``blocks`` in order in one fresh namespace (in the current directory)."""
    namespace: dict = {"__name__": "__doc_example__"}
    runs = {}
    for block in blocks:
        run = runs[block] = BlockRun(block)
        namespace["print"] = _recording_print(block.name, run.prints)
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                if block.is_doctest:
                    test = doctest.DocTestParser().get_doctest(block.code, namespace, block.id, block.name,
                                                               block.line - 1)
                    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
                    report: list[str] = []
                    runner.run(test, out=report.append, clear_globs=False)
                    namespace.update(test.globs)
                    if runner.failures:
                        run.doctest_report = "".join(report)
                else:
                    # dont_inherit: an example runs as a module of its own would, without this file's
                    # `from __future__ import annotations` (string annotations make dataclasses look up
                    # the defining module in sys.modules, which an example namespace is not)
                    exec(compile(block.source, block.name, "exec", dont_inherit=True), namespace)
            except Exception:
                run.error = traceback.format_exc()
        run.stdout = out.getvalue()
    return runs


def print_mismatches(run: BlockRun) -> list[str]:
    """One message per shown value that the block did not print."""
    if run.block.is_doctest:
        return [] if run.doctest_report is None else [run.doctest_report]
    problems = []
    for (first, last), expected in sorted(expected_prints(run.block).items()):
        texts = [text for line, text in run.prints if line is not None and first <= line <= last]
        where = f"{run.block.name}:{last}"
        if len(texts) != 1:
            problems.append(f"{where}: expected one print showing {expected!r}, the line printed {len(texts)} times")
            continue
        lines = texts[0].rstrip("\n").split("\n")
        actual = lines[0].rstrip()
        if len(lines) != 1:
            problems.append(f"{where}: printed {len(lines)} lines, a comment shows one: {texts[0]!r}")
        elif not value_matches(expected, actual):
            problems.append(f"{where}: doc shows {expected!r}, code prints {actual!r}")
    return problems


# -- CLI transcripts ------------------------------------------------------------------------------------------------
def _compared(lines) -> list[str]:
    return [line.rstrip() for line in lines if not TIMING_LINE.match(line)]


def transcript_matches(expected: list[str], actual: list[str]) -> bool:
    """Line-wise match: ``...`` in a line is any text, a line ``...`` is any number of lines; timings dropped."""
    pattern = "".join(r"(?:[^\n]*\n)*" if line.strip() == "..." else _ellipsis_pattern(line) + "\n"
                      for line in _compared(expected))
    return re.fullmatch(pattern, "".join(line + "\n" for line in _compared(actual))) is not None


def cli_args(argv: tuple[str, ...]) -> list[str]:
    if argv[:1] == ("polyseg",):
        return list(argv[1:])
    if argv[:3] == ("python", "-m", "polyseg_mol"):
        return list(argv[3:])
    raise AssertionError(f"transcript command {shlex.join(argv)!r} is neither polyseg nor python -m polyseg_mol")


def run_cli(argv: list[str], capsys) -> tuple[int | str | None, list[str]]:
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out.splitlines() + err.splitlines()


# -- the tests ------------------------------------------------------------------------------------------------------
PY_BLOCKS = [block for path in DOC_FILES for block in python_blocks(path)]
CLI_BLOCKS = [block for path in DOC_FILES for block in transcript_blocks(path)]


@contextlib.contextmanager
def _session_cache_kept():
    """Examples may configure this process's compiled-program cache; the session's comes back after."""
    saved = list(program_cache._configured)
    try:
        yield
    finally:
        program_cache._configured[:] = saved
        if "jax" in sys.modules:
            program_cache.apply()


@pytest.fixture(scope="module")
def doc_runs(tmp_path_factory):
    """``doc_runs(name)``: the runs of every python block of doc file ``name``, executed once per module."""
    cache: dict[str, dict[Block, BlockRun]] = {}

    def runs(name: str) -> dict[Block, BlockRun]:
        if name not in cache:
            workdir = tmp_path_factory.mktemp(re.sub(r"\W", "_", name))
            with contextlib.chdir(workdir), _session_cache_kept():
                cache[name] = run_python_blocks(python_blocks(ROOT / name))
        return cache[name]

    return runs


@pytest.mark.parametrize("block", PY_BLOCKS, ids=[b.id for b in PY_BLOCKS])
def test_python_example(block, doc_runs):
    run = doc_runs(block.name)[block]
    if run.error is not None:
        earlier = [b.id for b, r in doc_runs(block.name).items() if r.error and b.line < block.line]
        note = f" (earlier blocks of this file failed too: {', '.join(earlier)})" if earlier else ""
        pytest.fail(f"{block.id} raised{note}:\n{run.error}", pytrace=False)
    problems = print_mismatches(run)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("block", CLI_BLOCKS, ids=[b.id for b in CLI_BLOCKS])
def test_cli_transcript(block, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative outputs (r.nc) land here; 'missing/' does not exist
    problems = []
    for command in transcript(block):
        code, actual = run_cli(cli_args(command.argv), capsys)
        if not transcript_matches(list(command.expected), actual):
            problems.append(f"{block.name}:{command.line}: $ {shlex.join(command.argv)}  (exit {code})\n"
                            + "--- doc shows\n" + "\n".join(command.expected)
                            + "\n--- code prints\n" + "\n".join(actual))
    assert not problems, "\n\n".join(problems)


def test_examples_were_found():
    """Guard against a parser that silently finds nothing to check."""
    with_values = {b.name for b in PY_BLOCKS if b.is_doctest or expected_prints(b)}
    assert {"README.md", "docs/api.md", "docs/scenes.md"} <= with_values
    assert "docs/cli.md" in {b.name for b in CLI_BLOCKS}


# -- self-tests: the checks can fail --------------------------------------------------------------------------------
def _fabricated(code: str, tag: str = "python") -> Block:
    return Block("<selftest>", 1, tag, code)


def test_selftest_wrong_printed_value_is_detected():
    block = _fabricated("x = 2\nprint(x + 1)  # 4  (wrong on purpose)\nprint([0.0, 2.0])  # [0.0, 2.0]\n")
    run = run_python_blocks([block])[block]
    assert run.error is None and run.stdout == "3\n[0.0, 2.0]\n"
    assert print_mismatches(run) == ["<selftest>:2: doc shows '4', code prints '3'"]


def test_selftest_print_that_never_runs_is_detected():
    block = _fabricated("try:\n    pass\nexcept ValueError as exc:\n    print(exc)  # boom\n")
    (problem,) = print_mismatches(run_python_blocks([block])[block])
    assert "printed 0 times" in problem


def test_selftest_raising_block_is_reported_and_namespace_is_shared():
    first, second, third = (_fabricated("y = 5\n"), Block("<selftest>", 2, "python", "print(y)  # 5\n"),
                            Block("<selftest>", 3, "python", "import polyseg_mol\npolyseg_mol.no_such_name\n"))
    runs = run_python_blocks([first, second, third])
    assert print_mismatches(runs[second]) == []
    assert "AttributeError" in runs[third].error and '"<selftest>", line 4' in runs[third].error


def test_selftest_doctest_block():
    good, bad = _fabricated(">>> 1 + 1\n2\n"), _fabricated(">>> 1 + 1\n3\n")
    runs = run_python_blocks([good, bad])
    assert print_mismatches(runs[good]) == []
    assert "Expected:\n    3\nGot:\n    2" in print_mismatches(runs[bad])[0]


def test_selftest_value_convention():
    assert expected_value("# [ 0.  2.  5. 25.]") == "[ 0.  2.  5. 25.]"
    assert expected_value("# [0.  0.6 1.2]  (default: 51 times in [0, t_end])") == "[0.  0.6 1.2]"
    assert expected_value("# (4, 20, 10)   (time, z, s)") == "(4, 20, 10)"
    assert expected_value("# [0.5676 0.8783]  bottom and top cell at t = 25") == "[0.5676 0.8783]"
    assert value_matches("nan: not segregated by t = 1", "nan")
    assert value_matches("a: unknown 'x'; choose one of p, q, ...", "a: unknown 'x'; choose one of p, q, r")
    assert not value_matches("a: unknown 'x'; choose one of p, q, ...", "a: unknown 'x'; choose one of q, p")
    assert not value_matches("3.49", "3.4") and not value_matches("3.4", "3.49")
    assert not value_matches("nan: annotation", "na")


def test_selftest_transcript_convention():
    shown = ["steps            622 (rejected 0)", "wall time        0.172 s", "scene  x  (long ...)"]
    actual = ["steps            622 (rejected 0)", "wall time        9.999 s", "scene  x  (long text)"]
    assert transcript_matches(shown, actual)
    assert not transcript_matches(shown, [actual[0].replace("622", "623"), *actual[1:]])
    assert not transcript_matches(shown, actual[:1])
    assert transcript_matches(["a", "..."], ["a", "b", "c"]) and transcript_matches(["a", "..."], ["a"])
    assert not transcript_matches(["a", "..."], ["b", "a"])
    (command,) = transcript(_fabricated("$ polyseg run 'x y' --quiet\nout 1\n", tag=""))
    assert cli_args(command.argv) == ["run", "x y", "--quiet"] and command.expected == ("out 1",)
