"""Read a URScript program the way the controller runs it: the main function's statements, in order, with values.

Only the subset vpdrake writes is understood in depth (assignments of arithmetic over numbers
and earlier variables, calls with literal lists and `p[...]` poses); every other statement is
kept as "other" with its line number, so a checker can name it. Comments carry no meaning for
the controller; movej's trailing marker (`# view 3`) is kept only to word messages.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_BLOCK_OPENERS = ("def ", "while ", "if ", "thread ")
_MARKER = re.compile(r"^(?P<kind>home|via|view)(?:\s+(?P<index>\d+))?\b")


class ProgramError(ValueError):
    """The text is not a program the reader can follow (unbalanced blocks, unreadable statement); line is 1-based."""

    def __init__(self, line: int, message: str) -> None:
        super().__init__(f"line {line}: {message}")
        self.line = line


@dataclass(frozen=True)
class Statement:
    """One statement of the main function: kind assign | movej | sleep | call | other, with evaluated values."""

    line: int
    kind: str
    text: str
    name: str | None = None                                  # assigned variable or called function
    args: tuple[Any, ...] = ()                               # evaluated positional arguments / assigned value
    kwargs: dict[str, Any] = field(default_factory=dict)     # evaluated keyword arguments (movej's a, v, r)
    comment: str = ""

    @property
    def q(self) -> np.ndarray:
        """A movej's joint target (6,) rad."""
        return np.asarray(self.args[0], dtype=float)

    @property
    def marker_kind(self) -> str | None:
        m = _MARKER.match(self.comment)
        return m.group("kind") if m else None


@dataclass(frozen=True)
class Program:
    """The main function (`def NAME(): ... end` then `NAME()`), its statements and its nested functions."""

    name: str
    statements: list[Statement]
    functions: dict[str, list[tuple[int, str]]]   # nested def name -> its lines (number, text), def .. end
    top_level_other: list[Statement]               # statements outside the main function besides its call
    variables: dict[str, Any]                      # values after the main body's assignments

    @property
    def moves(self) -> list[Statement]:
        """The movej statements in program order."""
        return [s for s in self.statements if s.kind == "movej"]


def _split_comment(line: str) -> tuple[str, str]:
    """(code, comment) of one line: the first '#' outside a double-quoted string starts the comment."""
    in_str = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_str = not in_str
        elif ch == "#" and not in_str:
            return line[:i].rstrip(), line[i + 1:].strip()
    return line.rstrip(), ""


class _Evaluator:
    """Values of URScript expressions vpdrake writes: numbers, True/False, strings, lists, p[...], + - * /, names."""

    def __init__(self, variables: dict[str, Any], line: int) -> None:
        self.vars, self.line = variables, line

    def __call__(self, node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in ("True", "False"):
                return node.id == "True"
            if node.id not in self.vars:
                raise ProgramError(self.line, f"{node.id!r} is used before it is assigned")
            return self.vars[node.id]
        if isinstance(node, ast.List):
            return [self(e) for e in node.elts]
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id == "p":
            items = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
            return ("pose", [float(self(e)) for e in items])
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = self(node.operand)
            return -v if isinstance(node.op, ast.USub) else +v
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            a, b = self(node.left), self(node.right)
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b)):
                raise ProgramError(self.line, "arithmetic on something that is not a number")
            if isinstance(node.op, ast.Add):
                return a + b
            if isinstance(node.op, ast.Sub):
                return a - b
            if isinstance(node.op, ast.Mult):
                return a * b
            if b == 0:
                raise ProgramError(self.line, "division by zero")
            return a / b
        raise ProgramError(self.line, f"cannot evaluate {ast.unparse(node)[:60]!r}")


def _statement(code: str, comment: str, line: int, variables: dict[str, Any]) -> Statement:
    """Parse and evaluate one main-body statement; anything not understood is kind "other"."""
    try:
        # The subset vpdrake writes is also Python syntax (p[...] reads as a subscript).
        tree = ast.parse(code, mode="exec")
    except SyntaxError:
        return Statement(line, "other", code, comment=comment)
    if len(tree.body) != 1:
        return Statement(line, "other", code, comment=comment)
    node = tree.body[0]
    ev = _Evaluator(variables, line)
    if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
        value = ev(node.value)
        variables[node.targets[0].id] = value
        return Statement(line, "assign", code, node.targets[0].id, (value,), comment=comment)
    if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name):
        call = node.value
        name = call.func.id
        try:
            args = tuple(ev(a) for a in call.args)
            kwargs = {k.arg: ev(k.value) for k in call.keywords if k.arg is not None}
        except ProgramError:
            return Statement(line, "other", code, name, comment=comment)
        kind = {"movej": "movej", "sleep": "sleep"}.get(name, "call")
        if kind == "movej" and (len(args) != 1 or not isinstance(args[0], list) or len(args[0]) != 6):
            raise ProgramError(line, "a movej target needs a list of 6 joint values")
        return Statement(line, kind, code, name, args, kwargs, comment)
    return Statement(line, "other", code, comment=comment)


def read_program(text: str) -> Program:
    """The program's main function and what it does, statement by statement (raises ProgramError)."""
    lines = text.splitlines()
    stack: list[tuple[str, int]] = []          # open blocks: (opener, line)
    main_name: str | None = None
    statements: list[Statement] = []
    top_other: list[Statement] = []
    functions: dict[str, list[tuple[int, str]]] = {}
    current_fn: str | None = None
    variables: dict[str, Any] = {}
    called = False
    for n, raw in enumerate(lines, start=1):
        code, comment = _split_comment(raw)
        code = code.strip()
        if not code:
            continue
        depth = len(stack)
        if current_fn is not None:
            functions[current_fn].append((n, code))
        if code == "end":
            if not stack:
                raise ProgramError(n, "'end' without an open block")
            stack.pop()
            if current_fn is not None and len(stack) == 1:
                current_fn = None
            continue
        if code.startswith(("elif ", "else")) and code.endswith(":"):
            if not stack or not stack[-1][0].startswith(("if ", "elif ")):
                raise ProgramError(n, f"{code.split()[0]!r} outside an if block")
            continue
        if code.startswith(_BLOCK_OPENERS) and code.endswith(":"):
            opener = code.split()[0]
            if depth == 0:
                m = re.fullmatch(r"def ([A-Za-z_]\w*)\(\):", code)
                if m is None or main_name is not None:
                    top_other.append(Statement(n, "other", code, comment=comment))
                else:
                    main_name = m.group(1)
            elif depth == 1:
                m = re.fullmatch(r"def ([A-Za-z_]\w*)\([\w, ]*\):", code)
                if m is not None and opener == "def":
                    current_fn = m.group(1)
                    functions[current_fn] = [(n, code)]
                else:
                    statements.append(Statement(n, "other", code, comment=comment))
            stack.append((code, n))
            continue
        if depth == 0:
            if main_name is not None and code == f"{main_name}()" and not called:
                called = True
            else:
                top_other.append(Statement(n, "other", code, comment=comment))
        elif depth == 1 and stack[0][0].startswith("def ") and main_name is not None:
            statements.append(_statement(code, comment, n, variables))
        # Deeper lines belong to a nested function (kept above) or a block already flagged as "other".
    if stack:
        raise ProgramError(stack[-1][1], f"block {stack[-1][0]!r} is never closed with 'end'")
    if main_name is None:
        raise ProgramError(1, "no main function 'def NAME():'")
    if not called:
        raise ProgramError(len(lines), f"the main function {main_name}() is never called")
    return Program(main_name, statements, functions, top_other, variables)
