"""The package stays readable: no function of pfseg/ over 80 lines (docstring included).

Files are split by concept, not by a line count: a file over some length is
no reason to cut one concept in two (which is how a grab-bag module is made).
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pfseg"
MAX_FUNCTION_LINES = 80


def test_functions_stay_short():
    long_functions = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long_functions.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}: {length} lines")
    assert not long_functions, long_functions
