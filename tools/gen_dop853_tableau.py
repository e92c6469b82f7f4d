"""Write fmu_src/core/dop853_tableau.h from SciPy's DOP853; rerun if the tableau or format changes.

The Butcher tableau, the 5th/3rd-order error-estimator weights and the
dense-output coefficients of Hairer's DOP853 are read from
``scipy.integrate._ivp.dop853_coefficients`` and printed as C99 ``static const``
arrays.  Every number is written with 17 significant digits (``%.16e``), which
round-trips binary64 exactly; the script checks the round trip and the
structural properties the C integrator relies on.

The generated header is committed.  Regenerate it from the repository root with

    python tools/gen_dop853_tableau.py -o fmu_src/core/dop853_tableau.h

(without ``-o`` the header is written to stdout).  ``tests/test_dop853.py``
checks that the committed header equals the output of this script.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as dc

PER_LINE = 4


def fmt(x: float) -> str:
    """Format one coefficient with 17 significant digits (exact round trip)."""
    x = float(x)
    if not np.isfinite(x):
        raise ValueError(f"non-finite coefficient {x!r}")
    s = f"{x:.16e}"
    if float(s) != x:
        raise ValueError(f"{s} does not round-trip {x!r}")
    return s


def vector_body(values: Sequence[float], indent: str) -> list[str]:
    items = [fmt(v) for v in values]
    lines = []
    for k in range(0, len(items), PER_LINE):
        chunk = ", ".join(items[k : k + PER_LINE])
        last = k + PER_LINE >= len(items)
        lines.append(f"{indent}{chunk}{'' if last else ','}")
    return lines


def vector(name: str, values: np.ndarray, comment: str) -> list[str]:
    lines = [f"/* {comment} */", f"static const double {name}[{len(values)}] = {{"]
    lines += vector_body(values, "    ")
    lines.append("};")
    return lines


def matrix(name: str, values: np.ndarray, comment: str, row_comments: list[str]) -> list[str]:
    rows, cols = values.shape
    lines = [f"/* {comment} */", f"static const double {name}[{rows}][{cols}] = {{"]
    for i in range(rows):
        lines.append(f"    /* {row_comments[i]} */")
        lines.append("    {")
        lines += vector_body(values[i], "        ")
        lines.append("    }" + ("," if i + 1 < rows else ""))
    lines.append("};")
    return lines


def check_structure() -> None:
    """Assert the properties dop853.c relies on."""
    ns, nx = dc.N_STAGES, dc.N_STAGES_EXTENDED
    assert (ns, nx, dc.INTERPOLATOR_POWER) == (12, 16, 7)
    assert dc.C.shape == (nx,)
    assert dc.A.shape == (nx, nx)
    assert dc.B.shape == (ns,)
    assert dc.E3.shape == (ns + 1,)
    assert dc.E5.shape == (ns + 1,)
    assert dc.D.shape == (dc.INTERPOLATOR_POWER - 3, nx)
    assert np.all(np.triu(dc.A) == 0.0), "A must be strictly lower triangular"
    assert dc.C[0] == 0.0
    assert dc.C[ns] == 1.0
    assert np.array_equal(dc.A[ns, :ns], dc.B), "row 12 of A must be the weights B"
    assert np.all(dc.A[ns, ns:] == 0.0)
    # The error estimators do not use the FSAL stage f(t + h, y_new), so the C code
    # can estimate the error before evaluating it.
    assert dc.E3[ns] == 0.0
    assert dc.E5[ns] == 0.0


def generate() -> str:
    check_structure()
    ns, nx = dc.N_STAGES, dc.N_STAGES_EXTENDED
    out = [
        "/* GENERATED FILE -- DO NOT EDIT.",
        " *",
        " * DOP853 (Dormand-Prince 8(5,3), Hairer-Norsett-Wanner) coefficients, written by",
        " * tools/gen_dop853_tableau.py from scipy.integrate._ivp.dop853_coefficients",
        " * with 17 significant digits.  Regenerate from the repository root with",
        " *",
        " *     python tools/gen_dop853_tableau.py -o fmu_src/core/dop853_tableau.h",
        " *",
        " * Layout (stage indices are 0-based):",
        " *   stages 0..11  : the 12 stages of the method (stage 0 is f(t, y), FSAL);",
        " *   stage  12     : f(t + h, y_new), i.e. row 12 of A equals B;",
        " *   stages 13..15 : extra stages for the 7th-order dense output.",
        " * E5 and E3 are the 5th- and 3rd-order error-estimator weights over stages",
        " * 0..12 (their stage-12 entries are zero).  D holds the coefficients of the",
        " * last four dense-output polynomials over stages 0..15.",
        " */",
        "#ifndef NGFMU_DOP853_TABLEAU_H",
        "#define NGFMU_DOP853_TABLEAU_H",
        "",
        f"#define DOP853_N_STAGES {ns}",
        f"#define DOP853_N_STAGES_EXTENDED {nx}",
        f"#define DOP853_INTERPOLATOR_POWER {dc.INTERPOLATOR_POWER}",
        "",
    ]
    out += vector("dop853_C", dc.C, "nodes c_i")
    out.append("")
    out += matrix(
        "dop853_A",
        dc.A,
        "Runge-Kutta matrix a_ij (strictly lower triangular)",
        [f"stage {i}" for i in range(nx)],
    )
    out.append("")
    out += vector("dop853_B", dc.B, "8th-order weights b_i")
    out.append("")
    out += vector("dop853_E5", dc.E5, "5th-order error-estimator weights")
    out.append("")
    out += vector("dop853_E3", dc.E3, "3rd-order error-estimator weights")
    out.append("")
    out += matrix(
        "dop853_D",
        dc.D,
        "dense-output coefficients (polynomials 3..6)",
        [f"dense polynomial {i + 3}" for i in range(dc.D.shape[0])],
    )
    out += ["", "#endif /* NGFMU_DOP853_TABLEAU_H */", ""]
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", help="write the header here instead of stdout")
    args = parser.parse_args(argv)
    text = generate()
    if args.output:
        with open(args.output, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
