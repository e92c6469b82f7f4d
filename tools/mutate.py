"""Print a table of mutations the tests kill; run it before calling a numerical change done.

A mutation smoke test: do the tests notice a small plausible error in the numerics?

Each mutation below is a small change of the C (``fmu_src``) and/or of its numpy twin
(``ngfmu/models``): a sign, a factor 2, a swapped pair of coefficients, a dropped
generated term. One at a time, in a copy of the repository (``.venv``, ``dist``, ``.git``
left out), the script applies the mutation, runs a targeted pytest selection (the FMUs are
rebuilt from the copy's ``fmu_src`` by the tests' session fixture: ``PYTHONPATH`` points to
the copy, so ``ngfmu`` and its ``REPO_ROOT`` resolve there) and ``tools/make_references.py``
on freshly built FMUs, and reports per mutation which test files failed and whether
make_references refused. A mutation that nothing notices "survived".

Not part of the suite (a few minutes: one build and test run per mutation). Run it before
calling a numerical change done:

    .venv/bin/python tools/mutate.py                 # every mutation
    .venv/bin/python tools/mutate.py --list          # names and descriptions
    .venv/bin/python tools/mutate.py swap-w-pair     # some of them

Exit status 0 when every mutation was killed, 1 when some survived, 2 on a usage error or
when a mutation no longer applies (its old text is not found exactly once).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The tests that judge the numerics: the comparisons with the full model (NGDrift, checked
#: against scipy), the twins, the paper's (4.1)-(4.2) gap and the benchmark's sanity check.
#: Left out on purpose: the derivation-consistency and generated-text checks and the golden
#: files, which a mutation of both implementations can satisfy by regeneration.
TESTS = (
    "tests/test_compensator_vs_full_model.py",
    "tests/test_compensator_fmu.py",
    "tests/test_fmu_accuracy.py",
    "tests/test_paper.py",
    "tests/test_bench.py::test_compensator_cost_driver_runs_every_method",
    "tests/test_harmonics.py::test_ngdrift_with_six_harmonics_matches_scipy_over_30_days",
    "tests/test_harmonics.py::test_compensator_error_order_against_ngdrift",
    "tests/test_model_exchange.py::test_directional_derivatives_agree_with_finite_differences",
)

IGNORED = shutil.ignore_patterns(".venv", ".git", "dist", "out", "__pycache__",
                                 ".pytest_cache", ".ruff_cache", "*.egg-info")

SECOND_TERMS = "fmu_src/core/second_order_terms.c"
SECOND_NUMPY = "ngfmu/models/compensation.py"
FIRST_C = "fmu_src/core/first_approximation.c"
HARMONIC_TERMS = "fmu_src/core/harmonic_terms.c"
HARMONIC_SECOND = "fmu_src/core/harmonic_second.c"
DOP853_TABLEAU = "fmu_src/core/dop853_tableau.h"


@dataclass(frozen=True)
class Mutation:
    """Edits (file relative to the repository, exact old text, new text) applied together."""

    name: str
    description: str
    edits: tuple[tuple[str, str, str], ...]


MUTATIONS: tuple[Mutation, ...] = (
    Mutation("swap-w-pair",
             "W: 3 m11 m22 + m12 m21 -> m11 m22 + 3 m12 m21, in the C and the numpy",
             ((SECOND_TERMS, "const double t6 = 6*m11*t0;", "const double t6 = 2*m11*t0;"),
              (SECOND_TERMS, "const double t7 = 2*K3*m12;", "const double t7 = 6*K3*m12;"),
              (SECOND_NUMPY, "(3 * m11 * m22 + m12 * m21)", "(m11 * m22 + 3 * m12 * m21)"))),
    Mutation("swap-w-pair-c", "the same swap in the C only",
             ((SECOND_TERMS, "const double t6 = 6*m11*t0;", "const double t6 = 2*m11*t0;"),
              (SECOND_TERMS, "const double t7 = 2*K3*m12;", "const double t7 = 6*K3*m12;"))),
    Mutation("swap-w-pair-numpy", "the same swap in the numpy only",
             ((SECOND_NUMPY, "(3 * m11 * m22 + m12 * m21)", "(m11 * m22 + 3 * m12 * m21)"),)),
    Mutation("sign-w-first-order",
             "W: first-order term m21 sin(phi) -> -m21 sin(phi), C and numpy",
             ((SECOND_TERMS, "t1*t7 + t1 + (51.0/4.0)", "t1*t7 - t1 + (51.0/4.0)"),
              (SECOND_NUMPY, "w = (m21 * s - m22", "w = (-m21 * s - m22"))),
    Mutation("sign-omega-m11m11",
             "Omega: cos^2(phi) (m21^2 - m11^2)/2 -> (m21^2 + m11^2)/2 (the secular term of "
             "(4.1)), C and numpy",
             ((SECOND_TERMS, "+ t2*t8 - t2 +", "- t2*t8 + t2 +"),
              (SECOND_NUMPY, "(m21 * m21 - m11 * m11) / 2", "(m21 * m21 + m11 * m11) / 2"))),
    Mutation("sign-omega-m12m12-term",
             "Omega: m12^2 cos^2(phi) (3 mu^2 - 1 + 9 s^2 - ...)/4 with +1 for -1, C and numpy",
             ((SECOND_TERMS, "(5.0/2.0)*t3*t8 - 1.0/4.0*t3", "2*t3*t8 + 1.0/4.0*t3"),
              (SECOND_NUMPY, "(3 * mu * mu - 1 + 9 * s * s", "(3 * mu * mu + 1 + 9 * s * s"))),
    Mutation("drop-generated-omega-term",
             "Omega (generated C): the term (5/2) m12^2 sin^2(phi) dropped",
             ((SECOND_TERMS, " + (5.0/2.0)*t3*t8", ""),)),
    Mutation("sign-u1-c", "U~1 (generated C): the first-order m21 in c[5] negated",
             ((SECOND_TERMS, "const double t33 = m21 + 2*t32;",
               "const double t33 = -m21 + 2*t32;"),)),
    Mutation("sign-u1-numpy", "U1 (numpy): k + U1 -> k - U1",
             ((SECOND_NUMPY, "return _normalize(k + u1 + (u2",
               "return _normalize(k - u1 + (u2"),)),
    Mutation("u2-coefficient-factor-2-c",
             "U~2 (generated C): 5 m11 m22 cos^2(phi) in c[14] -> 10 m11 m22 cos^2(phi)",
             ((SECOND_TERMS, "c[14] = cphi*(5*m11*m22*t1", "c[14] = cphi*(10*m11*m22*t1"),)),
    Mutation("u2-factor-2-numpy", "U2 (numpy): the whole second-order periodic term doubled",
             ((SECOND_NUMPY, "u2 = _eval_antiderivative(sp_[\"c2\"]",
               "u2 = 2.0 * _eval_antiderivative(sp_[\"c2\"]"),)),
    Mutation("one-inversion-step-c",
             "method 3 (C): the inversion k0 -> K0 stops after one fixed-point step",
             (("fmu_src/core/second_approximation.c", "#define SA_INVERSION_MAX_ITER 100",
               "#define SA_INVERSION_MAX_ITER 1"),)),
    Mutation("swap-first-sigma-pair",
             "(3.1): f1sigma = m12 sin(phi), f2sigma = m11 q (m11 and m12 swapped), C and numpy",
             ((FIRST_C, "fa->f1sigma = p->m11 * s;\n    fa->f2sigma = p->m12 * q;",
               "fa->f1sigma = p->m12 * s;\n    fa->f2sigma = p->m11 * q;"),
              (SECOND_NUMPY, "return p.m21 * s, p.m22 * q, p.m11 * s, p.m12 * q",
               "return p.m21 * s, p.m22 * q, p.m12 * s, p.m11 * q"))),
    Mutation("swap-first-mu-pair",
             "(3.1): f1mu = m22 sin(phi), f2mu = m21 q (m21 and m22 swapped), C and numpy",
             ((FIRST_C, "fa->f1mu = p->m21 * s;\n    fa->f2mu = p->m22 * q;",
               "fa->f1mu = p->m22 * s;\n    fa->f2mu = p->m21 * q;"),
              (SECOND_NUMPY, "return p.m21 * s, p.m22 * q, p.m11 * s, p.m12 * q",
               "return p.m22 * s, p.m21 * q, p.m11 * s, p.m12 * q"))),
    Mutation("sign-improved-u-m21",
             "(3.2)/(3.4) u: - m21 mu nu cos(phi) s1 -> +, C and numpy",
             ((FIRST_C, "- m21 * mb * nb * c * s1 +", "+ m21 * mb * nb * c * s1 +"),
              (SECOND_NUMPY, "- p.m21 * mb * nb * c * s1", "+ p.m21 * mb * nb * c * s1"))),
    Mutation("sign-improved-v-m11",
             "(3.2)/(3.4) v: - m11 mu/nu cos(phi) s1 -> +, C and numpy",
             ((FIRST_C, "v = (-m11 * mb * inv_nu * c * s1", "v = (m11 * mb * inv_nu * c * s1"),
              (SECOND_NUMPY, "v = (-p.m11 * mb * inv_nu * c * s1",
               "v = (p.m11 * mb * inv_nu * c * s1"))),
    Mutation("factor-2-improved-v-m22",
             "(3.2)/(3.4) v: m22 cos^2(phi) c2 -> 2 m22 cos^2(phi) c2, C and numpy",
             ((FIRST_C, "s2p * c1 + c2p * c2));", "s2p * c1 + 2.0 * c2p * c2));"),
              (SECOND_NUMPY, "s2p * c1 + c2p * c2))", "s2p * c1 + 2.0 * c2p * c2))"))),
    Mutation("dop853-b-weight",
             "DOP853 (C): the 8th-order weight b1 changed in its 4th digit",
             ((DOP853_TABLEAU, "dop853_B[12] = {\n    5.4293734116568765e-02,",
               "dop853_B[12] = {\n    5.4303734116568765e-02,"),)),
    Mutation("dop853-error-weight",
             "DOP853 (C): the error-estimator weight E5[5] negated (wrong step control)",
             ((DOP853_TABLEAU, "0.0000000000000000e+00, -1.2251564463762044e+00,",
               "0.0000000000000000e+00, 1.2251564463762044e+00,"),)),
    Mutation("drift-field-sign-m22",
             "the full model (C drift field): m21 - 2 m22 cos(gamma) -> m21 + 2 m22 cos(gamma)",
             (("fmu_src/core/drift_field.h", "field->m21 - 2.0 * field->m22 * c",
               "field->m21 + 2.0 * field->m22 * c"),)),
    Mutation("drift-field-two-harmonics-only",
             "the full model keeps the two-harmonic formula whatever the higher harmonics",
             (("fmu_src/core/drift_field.h", "if (field->n_harmonics <= 2) {",
               "if (field->n_harmonics <= DRIFT_HARMONICS) {"),)),
    Mutation("chebyshev-powers-sign",
             "A, B in powers of c: U_j = 2c U_{j-1} - U_{j-2} -> + U_{j-2}",
             (("fmu_src/core/drift_field.c",
               "u[j][k] = (k > 0 ? 2.0 * u[j - 1][k - 1] : 0.0) - u[j - 2][k];",
               "u[j][k] = (k > 0 ? 2.0 * u[j - 1][k - 1] : 0.0) + u[j - 2][k];"),)),
    Mutation("drop-generated-torque-m16-term",
             "method 3 with harmonics (generated torque, C): a term of m16 dropped",
             ((HARMONIC_TERMS, "const double t102 = m1[3]*t55 - 32*m1[5]*t54;",
               "const double t102 = m1[3]*t55;"),)),
    Mutation("sign-generated-torque-m24-term",
             "method 3 with harmonics (generated torque, C): a term of m24 negated",
             ((HARMONIC_TERMS, "const double t8 = -m2[3]*t6 + m2[5]*t7 + 2*t5;",
               "const double t8 = m2[3]*t6 + m2[5]*t7 + 2*t5;"),)),
    Mutation("sign-second-harmonic-du1-a1",
             "method 3 with harmonics (construction, C): I = Dm U1 + DU1 A1 (sign of DU1 A1)",
             ((HARMONIC_SECOND, "apply_add(&u1, &a1, -1.0, e, index, &integrand);",
               "apply_add(&u1, &a1, 1.0, e, index, &integrand);"),)),
    Mutation("sign-second-harmonic-u2",
             "method 3 with harmonics (construction, C): U2 = -I/(i n)",
             ((HARMONIC_SECOND, "double ur = xi / n, ui = -xr / n;",
               "double ur = -xi / n, ui = xr / n;"),)),
    Mutation("jacobian-chebyshev-derivative",
             "the Jacobian's U_{j+1}' = 2 U_j + 2c U_j' - U_{j-1}' loses the factor 2 of U_j",
             (("fmu_src/core/drift_jacobian.c", "du_next = 2.0 * u + 2.0 * c * du - du_prev",
               "du_next = u + 2.0 * c * du - du_prev"),)),
)


class MutationError(Exception):
    """A mutation that no longer applies to the sources."""


def apply(mutation: Mutation, root: Path) -> dict[Path, str]:
    """Apply ``mutation`` in ``root``; returns the original text of each file changed."""
    originals: dict[Path, str] = {}
    for path, old, new in mutation.edits:
        file = root / path
        text = originals.get(file, file.read_text())
        originals.setdefault(file, text)
        current = file.read_text()
        if current.count(old) != 1:
            restore(originals)
            raise MutationError(f"{mutation.name}: {old!r} occurs {current.count(old)} "
                                f"times in {path}, not once")
        file.write_text(current.replace(old, new))
    return originals


def restore(originals: dict[Path, str]) -> None:
    """Undo :func:`apply`."""
    for file, text in originals.items():
        file.write_text(text)


@dataclass
class Outcome:
    """What noticed one mutation."""

    name: str
    failed: dict[str, int]
    """test file -> number of failed tests"""
    refused: bool
    seconds: float

    @property
    def killed(self) -> bool:
        return bool(self.failed) or self.refused


def _env(root: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root)
    env["NGFMU_TEST_CROSS"] = "0"  # the selection runs the Linux binaries only
    env.pop("PYTEST_ADDOPTS", None)
    return env


def run_tests(root: Path, tests: tuple[str, ...]) -> tuple[dict[str, int], str]:
    """Failed tests per file of a pytest run of ``tests`` in ``root``, and its output."""
    command = [sys.executable, "-m", "pytest", "-q", "-rfE", "--tb=no", "-p",
               "no:cacheprovider", *tests]
    run = subprocess.run(command, cwd=root, env=_env(root), capture_output=True, text=True,
                         check=False)
    failed: dict[str, int] = {}
    for line in run.stdout.splitlines():
        match = re.match(r"(FAILED|ERROR) (tests/[^:\s]+)", line)
        if match:
            failed[match.group(2)] = failed.get(match.group(2), 0) + 1
    if run.returncode not in (0, 1) and not failed:
        failed[f"(pytest exit status {run.returncode})"] = 1
    return failed, run.stdout + run.stderr


def make_references_refuses(root: Path) -> bool:
    """Build the FMUs of ``root`` and run make_references into a scratch folder."""
    dist = root / "dist"
    out = Path(tempfile.mkdtemp(prefix="mutate-refs-"))
    try:
        build = subprocess.run([sys.executable, "build_fmu.py", "--linux-only", "--dist",
                                str(dist), "--model", "NGDrift", "--model", "NGCompensator"],
                               cwd=root, env=_env(root), capture_output=True, text=True,
                               check=False)
        if build.returncode != 0:
            return True  # a mutation that does not build is noticed
        run = subprocess.run([sys.executable, "tools/make_references.py", "--fmu-dir",
                              str(dist), "--out", str(out)], cwd=root, env=_env(root),
                             capture_output=True, text=True, check=False)
        return run.returncode != 0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def check_copy(root: Path) -> None:
    """Refuse to run unless ``ngfmu`` imports from the copy (PYTHONPATH before site)."""
    probe = subprocess.run([sys.executable, "-c",
                            "import ngfmu.fmu.build as b; print(b.REPO_ROOT)"],
                           cwd=root, env=_env(root), capture_output=True, text=True, check=True)
    if Path(probe.stdout.strip()).resolve() != root.resolve():
        raise SystemExit(f"ngfmu resolves to {probe.stdout.strip()}, not the copy {root}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutations to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--tests", nargs="+", default=list(TESTS),
                        help="pytest selection (default: %(default)s)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the unmutated run that must pass")
    args = parser.parse_args(argv)
    by_name = {m.name: m for m in MUTATIONS}
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:28s} {m.description}")
        return 0
    unknown = [n for n in args.names if n not in by_name]
    if unknown:
        print(f"error: unknown mutation(s) {unknown}; see --list", file=sys.stderr)
        return 2
    selected = [by_name[n] for n in args.names] if args.names else list(MUTATIONS)
    tests = tuple(args.tests)

    root = Path(tempfile.mkdtemp(prefix="ngfmu-mutate-")) / "repo"
    shutil.copytree(ROOT, root, ignore=IGNORED)
    try:
        check_copy(root)
        if not args.no_baseline:
            failed, output = run_tests(root, tests)
            if failed or make_references_refuses(root):
                print(output[-3000:], file=sys.stderr)
                print("error: the unmutated copy does not pass; nothing to compare",
                      file=sys.stderr)
                return 2
        outcomes = []
        for mutation in selected:
            start = time.perf_counter()
            try:
                originals = apply(mutation, root)
            except MutationError as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            try:
                failed, _ = run_tests(root, tests)
                refused = make_references_refuses(root)
            finally:
                restore(originals)
            outcome = Outcome(mutation.name, failed, refused, time.perf_counter() - start)
            outcomes.append(outcome)
            print(_row(outcome), flush=True)
    finally:
        shutil.rmtree(root.parent, ignore_errors=True)
    print()
    print(format_table(outcomes, by_name))
    return 0 if all(o.killed for o in outcomes) else 1


def _row(o: Outcome) -> str:
    failed = ", ".join(f"{Path(f).name.removeprefix('test_').removesuffix('.py')} {n}"
                       for f, n in sorted(o.failed.items())) or "-"
    return (f"{o.name:28s} {'killed' if o.killed else 'SURVIVED':8s} "
            f"{'refused' if o.refused else 'accepted':8s} {o.seconds:5.0f}s  {failed}")


def format_table(outcomes: list[Outcome], by_name: dict[str, Mutation]) -> str:
    """The closing table: mutation, verdict, make_references, failed tests per file."""
    lines = [f"{'mutation':28s} {'verdict':8s} {'make_ref':8s} {'time':>6s}  "
             "failed tests (file: count)"]
    lines += [_row(o) for o in outcomes]
    survivors = [o.name for o in outcomes if not o.killed]
    lines.append(f"{len(outcomes) - len(survivors)} of {len(outcomes)} killed"
                 + (f"; survived: {', '.join(survivors)}" if survivors else ""))
    for name in survivors:
        lines.append(f"  {name}: {by_name[name].description}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
