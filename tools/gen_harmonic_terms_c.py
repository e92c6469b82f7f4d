"""Generate fmu_src/core/harmonic_terms.h/.c; rerun when tools/derive_harmonics.py changes.

From the sympy derivation of ``tools/derive_harmonics.py`` (the first approximation with the higher
harmonics of harmonics.md: the polynomials b(mu) and G(mu) of mu-bar' = (1 - mu^2) b and
sigma-bar' = G).

Both files are committed. Regenerate them from the repository root with

    python tools/gen_harmonic_terms_c.py

``--check`` only compares the committed files with the output and fails if they differ;
``tests/test_harmonics.py`` does the same.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
FILES = {"harmonic_terms.h": "emit_h_first", "harmonic_terms.c": "emit_c_first"}


def generated() -> dict[str, str]:
    """The text of each generated file, by name."""
    spec = importlib.util.spec_from_file_location("derive_harmonics",
                                                  ROOT / "tools" / "derive_harmonics.py")
    if spec is None or spec.loader is None:
        raise ImportError("cannot load tools/derive_harmonics.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["derive_harmonics"] = module
    spec.loader.exec_module(module)
    return {name: getattr(module, emitter)() for name, emitter in FILES.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="fail if the committed files differ from the output")
    args = parser.parse_args(argv)
    stale = []
    for name, text in generated().items():
        path = CORE / name
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
    if stale:
        print("stale: " + ", ".join(stale) + " (run python tools/gen_harmonic_terms_c.py)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
