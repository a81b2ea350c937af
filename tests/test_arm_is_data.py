"""The arm is data: only the model files, the arm descriptions (models/robots/) and the scenarios
name an arm or hold its dimensions; the code reads them.

The check reads the package's code and the examples as Python (identifiers, string literals and
numbers; docstrings and comments may say which arm the paper used) and fails on an arm's name or
on one of the UR3's DH lengths. The benchmarks compare named arms on purpose and are not read.
"""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
CODE = sorted((ROOT / "fml_drake").rglob("*.py")) + sorted((ROOT / "systems").rglob("*.py")) + \
    sorted((ROOT / "examples").glob("*.py"))
ARM_NAMES = re.compile(r"ur3|ur5|ur10|ur16|ur20|panda|franka|fr3|iiwa|kinova|jaco|gen3|xarm", re.IGNORECASE)
# frame and joint names of a model: the arm's description names them, the code asks it
MODEL_FRAMES = re.compile(r"^(tool0|tool_tip|base_link|ee_link|flange|\w*_joint\d?|\w*_link\d?)$")
UR3_DH_LENGTHS = {0.1519, 0.24365, 0.21325, 0.11235, 0.08535, 0.0819}


def _docstrings(tree) -> set:
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                found.add(id(first.value))
    return found


def arm_mentions(source: str) -> list:
    """(line, what) for every identifier, string literal or number of the code that names an arm."""
    tree = ast.parse(source)
    docstrings = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        words = []
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            words = [node.value]
        elif isinstance(node, ast.Constant) and isinstance(node.value, float) and abs(node.value) in UR3_DH_LENGTHS:
            found.append((node.lineno, f"the UR3 DH length {node.value}"))
        elif isinstance(node, ast.Name):
            words = [node.id]
        elif isinstance(node, ast.Attribute):
            words = [node.attr]
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            words = [node.name]
        elif isinstance(node, ast.alias):
            words = [node.name, node.asname or ""]
        found += [(getattr(node, "lineno", 0), repr(w)) for w in words if ARM_NAMES.search(w)]
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and MODEL_FRAMES.match(node.value):
            found.append((node.lineno, f"the model frame {node.value!r}"))
    return found


def test_no_code_outside_the_models_and_scenarios_names_an_arm():
    offending = [f"{path.relative_to(ROOT)}:{line}: {what}" for path in CODE
                 for line, what in arm_mentions(path.read_text(encoding="utf-8"))]
    assert len(CODE) > 40 and offending == []


def test_the_check_finds_an_arm_named_in_code_but_not_in_a_docstring_or_comment():
    source = '"""Runs a UR3."""\n# the ur3 again\ndef f():\n    """On a Panda."""\n    return load("ur5")\n' \
             'UR3_HOME = 0.24365\nframe = plant.GetFrameByName("tool_tip")\n'
    assert sorted(line for line, _ in arm_mentions(source)) == [5, 6, 6, 7]
