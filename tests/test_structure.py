"""The code's shape as contributors rely on it: small modules with one job, and suites only in wldm/envs/."""

import ast
from pathlib import Path

WLDM = Path(__file__).resolve().parents[1] / "wldm"
MAX_FILE_LINES, MAX_FUNCTION_LINES = 400, 60


def modules() -> list[tuple[Path, ast.Module]]:
    return [(path, ast.parse(path.read_text())) for path in sorted(WLDM.rglob("*.py"))]


def test_no_module_over_400_lines_and_no_function_over_60():
    long_files = [f"{p.relative_to(WLDM)} ({len(p.read_text().splitlines())})" for p, _ in modules()
                  if len(p.read_text().splitlines()) > MAX_FILE_LINES]
    long_functions = [f"{p.relative_to(WLDM)}:{node.name} ({node.end_lineno - node.lineno + 1})"
                      for p, tree in modules() for node in ast.walk(tree)
                      if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                      and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long_files, f"modules over {MAX_FILE_LINES} lines: {long_files}"
    assert not long_functions, f"functions over {MAX_FUNCTION_LINES} lines (docstrings included): {long_functions}"


def test_no_module_outside_wldm_envs_names_a_suite():
    """Every suite-specific choice is its definition's (wldm.envs.registry): a string literal naming a built-in
    suite outside ``wldm/envs/`` is a hard-coded branch or default (docstrings, which show commands, aside)."""
    names = {"metaworld", "kitchen"}
    found = []
    for path, tree in modules():
        if path.is_relative_to(WLDM / "envs"):
            continue
        docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                      if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
                      and node.body and isinstance(node.body[0], ast.Expr)}
        found += [f"{path.relative_to(WLDM)}:{node.lineno}" for node in ast.walk(tree)
                  if isinstance(node, ast.Constant) and node.value in names and id(node) not in docstrings]
    assert not found, f"suite names in code outside wldm/envs/: {found}"


TESTS = Path(__file__).resolve().parent
MAX_TEST_FILE_LINES = 600
TEST_AREAS = ("envs", "data", "modules", "objectives", "eval", "reproduce", "train")


def test_tests_live_by_area_and_no_test_file_is_over_600_lines():
    long_files = [f"{p.relative_to(TESTS)} ({n})" for p in sorted(TESTS.rglob("test_*.py"))
                  if (n := len(p.read_text().splitlines())) > MAX_TEST_FILE_LINES]
    missing = [area for area in TEST_AREAS if not any((TESTS / area).glob("test_*.py"))]
    assert not long_files, f"test files over {MAX_TEST_FILE_LINES} lines: {long_files}"
    assert not missing, f"test areas without tests: {missing}"
