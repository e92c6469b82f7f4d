"""Compile the C sources and package the FMUs: ``python build_fmu.py`` writes dist/*.fmu."""

import sys

from ngfmu.fmu.build import main

if __name__ == "__main__":
    sys.exit(main())
