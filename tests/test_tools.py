"""The committed generated files and their generators stay in step.

:data:`GENERATED` lists every committed file that a script makes, with its generator and
the test that checks it against the generator. A file under ``fmu_src/`` that says it is
generated, and every file under ``docs/`` and ``tests/references/``, must be listed, and
every script in ``tools/`` must say in the first line of its docstring what it makes and
when to rerun it. The expensive generators (``ngfmu accuracy`` runs the FMUs for minutes,
tools/accuracy_table.py the numpy models) are not rerun here: their files get the cheap
checks below, and the FMU outputs in tests/references are compared with fresh runs by
tests/test_regression.py.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

from ngfmu.reports import accuracy

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ROOT / "tools"
REFERENCES = ROOT / "tests" / "references"

GENERATED: dict[str, tuple[str, str]] = {
    "fmu_src/core/dop853_tableau.h": (
        "tools/gen_dop853_tableau.py", "tests/test_dop853.py::test_tableau_header_is_up_to_date"),
    "fmu_src/core/second_order_terms.h": (
        "tools/gen_second_order_c.py",
        "tests/test_second_approximation_c.py::test_generated_files_are_current"),
    "fmu_src/core/second_order_terms.c": (
        "tools/gen_second_order_c.py",
        "tests/test_second_approximation_c.py::test_generated_files_are_current"),
    "docs/accuracy.md": (
        "ngfmu/reports/accuracy.py",
        "tests/test_tools.py::test_accuracy_report_is_rendered_from_its_figures"),
    "docs/accuracy.json": (
        "ngfmu/reports/accuracy.py",
        "tests/test_tools.py::test_accuracy_figures_are_of_the_current_grid"),
    "fmu_src/core/harmonic_terms.h": (
        "tools/gen_harmonic_terms_c.py",
        "tests/test_harmonics.py::test_generated_harmonic_terms_are_current"),
    "fmu_src/core/harmonic_terms.c": (
        "tools/gen_harmonic_terms_c.py",
        "tests/test_harmonics.py::test_generated_harmonic_terms_are_current"),
    "tests/references/README.md": (
        "tools/make_references.py",
        "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
    "tests/references/NGDrift/NGDrift_ref.opt": (
        "tools/make_references.py",
        "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
    "tests/references/NGCompensator/NGCompensator_ref.opt": (
        "tools/make_references.py",
        "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
    "tests/references/NGDrift/NGDrift_ref.csv": (
        "tools/make_references.py",
        "tests/test_regression.py::test_simulate_fmu_matches_reference"),
    "tests/references/NGCompensator/NGCompensator_ref.csv": (
        "tools/make_references.py",
        "tests/test_regression.py::test_simulate_fmu_matches_reference"),
    "tests/references/NGCompensator/NGCompensator_in.csv": (
        "tools/make_references.py", "tests/test_regression.py::test_references_are_consistent"),
    **{f"tests/references/harmonics/{name}": ("tools/make_references.py", check)
       for name, check in (
           ("README.md", "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
           ("NGDrift/NGDrift_ref.opt",
            "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
           ("NGCompensator/NGCompensator_ref.opt",
            "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
           ("NGDrift/NGDrift_start.opt",
            "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
           ("NGCompensator/NGCompensator_start.opt",
            "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
           ("NGDrift/NGDrift_ref.csv", "tests/test_harmonics.py::test_harmonic_references"),
           ("NGCompensator/NGCompensator_ref.csv",
            "tests/test_harmonics.py::test_harmonic_references"),
           ("NGCompensator/NGCompensator_in.csv",
            "tests/test_harmonics.py::test_harmonic_references"))},
    "tests/references/NGDrift/NGDrift_start.opt": (
        "tools/make_references.py",
        "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
    "tests/references/NGCompensator/NGCompensator_start.opt": (
        "tools/make_references.py",
        "tests/test_tools.py::test_reference_texts_are_those_of_the_generator"),
    **{f"examples/calibration/{name}": (
        "tools/make_calibration_example.py",
        "tests/test_calibrate.py::test_example_is_that_of_its_generator")
       for name in ("campaign.toml", "plan_single.toml", "record_1.csv", "record_2.csv",
                    "record_3.csv")},
}
"""Committed file: (its generator, the test that keeps it in step with the generator)."""

TOOL_PRODUCTS: dict[str, str] = {
    "accuracy_table.py": "accuracy tables",
    "derive_averaging.py": "second_order_terms.h/.c",
    "gen_dop853_tableau.py": "fmu_src/core/dop853_tableau.h",
    "gen_second_order_c.py": "fmu_src/core/second_order_terms.h/.c",
    "make_references.py": "tests/references/",
    "mutate.py": "a table of mutations",
    "derive_harmonics.py": "harmonic_terms.h/.c",
    "gen_harmonic_terms_c.py": "fmu_src/core/harmonic_terms.h/.c",
    "make_calibration_example.py": "examples/calibration/",
    "derive_moving.py": "the moving-base averaging",
}
"""What the first docstring line of each tools/ script must name."""

GENERATED_MARK = re.compile(r"GENERATED FILE|GENERATED by|Generated by")


def _load_tool(name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _first_docstring_line(path: Path) -> str:
    docstring = ast.get_docstring(ast.parse(path.read_text()))
    assert docstring, f"{path.name} has no module docstring"
    return docstring.splitlines()[0]


def test_every_generated_file_is_listed():
    marked = {path.relative_to(ROOT).as_posix() for path in (ROOT / "fmu_src").rglob("*")
              if path.is_file() and GENERATED_MARK.search(path.read_text(errors="replace"))}
    outputs = {path.relative_to(ROOT).as_posix()
               for folder in (ROOT / "docs", REFERENCES) for path in folder.rglob("*")
               if path.is_file()}
    assert marked, "the scan for the generated mark found nothing"
    assert sorted((marked | outputs) - set(GENERATED)) == []
    assert sorted(name for name in GENERATED if not (ROOT / name).is_file()) == []


def test_each_generated_file_has_its_generator_and_a_check_that_exists():
    for name, (generator, check) in GENERATED.items():
        assert (ROOT / generator).is_file(), (name, generator)
        test_file, test_name = check.split("::")
        tree = ast.parse((ROOT / test_file).read_text())
        functions = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
        assert test_name in functions, (name, check)


@pytest.mark.parametrize("script", sorted(path.name for path in TOOLS.glob("*.py")))
def test_tool_docstring_first_line_says_what_it_makes_and_when_to_rerun(script):
    assert script in TOOL_PRODUCTS, f"tools/{script}: add what it makes to TOOL_PRODUCTS"
    line = _first_docstring_line(TOOLS / script)
    assert TOOL_PRODUCTS[script] in line, line
    assert re.search(r"\b(re)?run\b", line), f"tools/{script}: say when to rerun it: {line}"


def test_each_generator_names_its_files_in_its_first_docstring_line():
    for name, (generator, _check) in GENERATED.items():
        if not generator.startswith("tools/"):
            continue
        line = _first_docstring_line(ROOT / generator)
        path = Path(name)
        names = [path.stem, *(f"{parent.as_posix()}/" for parent in path.parents
                              if parent != Path("."))]
        assert any(candidate in line for candidate in names), (name, line)


def _figures() -> dict:
    """docs/accuracy.json as :func:`ngfmu.reports.accuracy.measure` returned it (JSON keeps
    the horizons, int keys in days, as strings)."""
    figures = json.loads((ROOT / "docs" / "accuracy.json").read_text())

    def by_day(errors: dict) -> dict:
        return {method: {int(day): value for day, value in per_day.items()}
                for method, per_day in errors.items()}

    for entry in [*figures["grid"], *figures["near_pole"].values()]:
        entry["errors"] = by_day(entry["errors"])
    return figures


def test_accuracy_report_is_rendered_from_its_figures():
    """docs/accuracy.md is what report() makes of docs/accuracy.json today."""
    assert accuracy.report(_figures()) == (ROOT / "docs" / "accuracy.md").read_text(), (
        "docs/accuracy.md is stale; rerun `ngfmu accuracy` (minutes)")


def test_accuracy_figures_are_of_the_current_grid():
    """The measured cases, methods and horizons are those the generator would run now."""
    figures = _figures()
    assert [row["case"] for row in figures["grid"]] == [
        case.__dict__ for case in accuracy.grid((*accuracy.COMBINATIONS, "harmonics"))]
    assert {name: entry["parameters"] for name, entry in figures["near_pole"].items()} == \
        accuracy.NEAR_POLE_CASES
    for entry in [*figures["grid"], *figures["near_pole"].values()]:
        assert list(entry["errors"]) == list(accuracy.METHODS)
        for per_day in entry["errors"].values():
            assert list(per_day) == list(accuracy.HORIZONS_DAYS)
            assert all(value >= 0 for value in per_day.values())


def _without_fmpy_version(text: str) -> str:
    # the README records the fmpy that made the references, not the one installed now
    return re.sub(r"\(fmpy [^)]*\)", "(fmpy)", text)


def test_reference_texts_are_those_of_the_generator():
    """README.md, the .opt files and the CSV columns are what make_references.py writes."""
    make = _load_tool("make_references")
    assert _without_fmpy_version((REFERENCES / "README.md").read_text()) == \
        _without_fmpy_version(make.readme_text())
    for model in ("NGDrift", "NGCompensator"):
        assert (REFERENCES / model / f"{model}_ref.opt").read_text() == make.opt_text()
        header = (REFERENCES / model / f"{model}_ref.csv").read_text().split("\n", 1)[0]
        assert header.split(",") == ["time", *make.outputs(model)], model
    inputs = (REFERENCES / "NGCompensator" / "NGCompensator_in.csv").read_text()
    assert inputs.split("\n", 1)[0].split(",") == ["time", *make.INPUTS]
    for model, parameters in (("NGDrift", make.DRIFT_PARAMETERS),
                              ("NGCompensator", make.COMPENSATOR_PARAMETERS)):
        assert (REFERENCES / model / f"{model}_start.opt").read_text() == \
            make.start_text(parameters), model
    harmonics = REFERENCES / "harmonics"
    assert _without_fmpy_version((harmonics / "README.md").read_text()) == \
        _without_fmpy_version(make.harmonics_readme_text())
    for model in ("NGDrift", "NGCompensator"):
        assert (harmonics / model / f"{model}_ref.opt").read_text() == make.opt_text()
        assert (harmonics / model / f"{model}_start.opt").read_text() == \
            make.start_text(make.HARMONIC_PARAMETERS), model


def test_every_mutation_applies_once_and_names_tests_that_exist():
    """tools/mutate.py's list against today's sources (a change of the C that moves a
    mutated line shows here, not after the first minutes of a mutation run)."""
    mutate = _load_tool("mutate")
    root = TOOLS.parent
    names = [m.name for m in mutate.MUTATIONS]
    assert len(names) == len(set(names))
    for mutation in mutate.MUTATIONS:
        for path, old, new in mutation.edits:
            assert old != new, mutation.name
            assert (root / path).read_text().count(old) == 1, (mutation.name, path, old)
        for test in mutate.selection(mutation):
            file, _, function = test.partition("::")
            function = function.partition("[")[0]
            text = (root / file).read_text()
            assert not function or f"def {function}(" in text, (mutation.name, test)
    assert set(mutate.FMUS_NEEDED) <= {t for m in mutate.MUTATIONS for t in mutate.selection(m)}
