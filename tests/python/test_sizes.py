"""Sizes that keep the package readable: modules of about 400 lines at most, and functions whose code
(after the docstring) fits in 80 lines unless a comment at its top says why it is longer."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "sgbot"
MAX_MODULE_LINES = 420  # "about 400": a module a little over is fine, one of 600 is two modules
MAX_FUNCTION_CODE_LINES = 80


def _code_start(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """The first line of a function's code: after its docstring when it has one."""
    first = node.body[0]
    is_docstring = (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    )
    return first.end_lineno + 1 if is_docstring and len(node.body) > 1 else first.lineno


def long_functions(path: Path, root: Path = PACKAGE) -> list[str]:
    """Functions of ``path`` whose code runs over the limit without a comment on its first line."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    out = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            start = _code_start(node)
            length = node.end_lineno - start + 1
            explained = lines[start - 1].strip().startswith("#")
            if length > MAX_FUNCTION_CODE_LINES and not explained:
                out.append(
                    f"{path.relative_to(root.parent)}:{node.lineno} {node.name}: {length} lines of code"
                )
    return out


def test_modules_stay_about_400_lines():
    big = [
        f"{p.relative_to(PACKAGE.parent)}: {n} lines"
        for p in sorted(PACKAGE.rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    ]
    assert not big, "modules over the limit (split them by concern):\n" + "\n".join(big)


def test_long_functions_say_why():
    found = [line for p in sorted(PACKAGE.rglob("*.py")) for line in long_functions(p)]
    assert not found, "functions over the limit with no reason comment at their top:\n" + "\n".join(found)


def test_the_function_check_sees_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_CODE_LINES + 1))
    plain = tmp_path / "sgbot" / "plain.py"
    plain.parent.mkdir()
    plain.write_text(f'def f():\n    """Doc."""\n{body}\n', encoding="utf-8")
    explained = tmp_path / "sgbot" / "explained.py"
    explained.write_text(
        f'def f():\n    """Doc."""\n    # long: one step per term\n{body}\n', encoding="utf-8"
    )
    root = tmp_path / "sgbot"
    assert len(long_functions(plain, root)) == 1 and long_functions(explained, root) == []
