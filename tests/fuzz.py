"""Fuzz the FMI 2.0 API of the FMUs under AddressSanitizer and UndefinedBehaviorSanitizer.

    python tests/fuzz.py --model NGDrift --runs 100000 [--seconds S] [--corpus DIR] [--edition 3]

For each model, the harness ``tests/c/fuzz_fmi2.c`` (with ``--edition 3``:
``tests/c/fuzz_fmi3.c`` and the FMI 3.0 layer) is linked with the model's staged
sources (:func:`ngfmu.fmu.build.stage_sources`) and

* with clang and libFuzzer: built with ``-fsanitize=fuzzer,address,undefined
  -fno-sanitize-recover=all -g -O1`` and run coverage-guided for ``--runs`` inputs
  (``-runs``) or ``--seconds`` (``-max_total_time``), whichever ends first;
* otherwise (or with ``--standalone``): built with the C compiler and ASan + UBSan and
  ``-DFUZZ_STANDALONE``, whose ``main()`` runs ``--runs`` pseudo-random inputs from a
  seeded xorshift generator (no coverage guidance).

It prints one summary line per model, ``<Model>: <driver>: N sequences, M crashes``
(``<Model> (FMI 3.0): ...`` for the FMI 3.0 edition),
with executions, coverage (libFuzzer's ``cov``: edges, ``ft``: features), corpus size
and time; on a crash the report, the input file and how to replay it. Exit status 0
when no model crashed, 1 on a crash, 2 when a build failed.

A nightly-sized run is ``--runs 100000`` or more per model. With ``--corpus DIR`` the
inputs that found new coverage are kept in ``DIR/<Model>`` and reused next time.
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
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

try:
    import ngfmu  # noqa: F401  (installed, or the checkout is on sys.path)
except ModuleNotFoundError:  # run as a script from a checkout: python tests/fuzz.py
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ngfmu.fmu.build import FMI3_LAYER_SOURCE, LAYER_SOURCE, stage_sources
from ngfmu.fmu.compiler import SANITIZERS, WARNINGS, BuildError, compiler, fmi_headers_dir
from ngfmu.fmu.variables import MODELS, ModelSpec

HARNESS = Path(__file__).resolve().parent / "c" / "fuzz_fmi2.c"
HARNESSES = {2: (HARNESS, LAYER_SOURCE),
             3: (Path(__file__).resolve().parent / "c" / "fuzz_fmi3.c", FMI3_LAYER_SOURCE)}
"""Per FMI edition: the harness and the generic layer it is linked with."""
BASE_FLAGS = ("-std=c99", "-g", "-O1")
LIBFUZZER_FLAGS = ("-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
                   "-fno-omit-frame-pointer")
SANITIZER_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
    "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
}
CLANG_NAMES = ("clang", "clang-14", "clang-15", "clang-16", "clang-17", "clang-18", "clang-19")
DEFAULT_TIMEOUT = 30
"""Seconds one input may take before libFuzzer reports it as a hang."""

_SUMMARY = re.compile(r"(\d+) sequences, (\d+) crashes")
_STATUS_LINE = re.compile(r"^#(\d+)\s+\S+\s+cov: (\d+) ft: (\d+) corp: (\d+)/", re.MULTILINE)
_EXECUTED = re.compile(r"stat::number_of_executed_units: (\d+)")
_ARTIFACT = re.compile(r"Test unit written to (\S+)")


@dataclass
class FuzzResult:
    """What one fuzzing run of one model gave."""

    driver: str  # "libFuzzer" or "standalone"
    returncode: int
    executions: int
    seconds: float
    crashes: int
    coverage: int | None = None  # libFuzzer: covered edges ("cov")
    features: int | None = None  # libFuzzer: features ("ft")
    corpus: int | None = None
    artifacts: list[Path] = field(default_factory=list)
    log: str = ""

    def summary(self, model: str) -> str:
        """``<Model>: <driver>: N sequences, M crashes (...)``."""
        extra = [f"{self.seconds:.1f} s"]
        if self.coverage is not None:
            extra[:0] = [f"cov {self.coverage}", f"ft {self.features}", f"corpus {self.corpus}"]
        return (f"{model}: {self.driver}: {self.executions} sequences, {self.crashes} crashes "
                f"({', '.join(extra)})")


def sanitizer_env() -> dict[str, str]:
    """The environment of the fuzzer runs: sanitizer options, no call tracing."""
    env = {**os.environ, **SANITIZER_ENV}
    env.pop("FUZZ_TRACE", None)
    return env


def clang() -> str | None:
    """The clang to build the libFuzzer target with: $FUZZ_CC, else the first clang found."""
    override = os.environ.get("FUZZ_CC")
    if override:
        return shutil.which(override)
    for name in CLANG_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def libfuzzer_unavailable(workdir: Path) -> str | None:
    """Why a libFuzzer target cannot be built and run here, or None when it can."""
    cc = clang()
    if cc is None:
        return ("clang is not installed (Debian: apt-get install --no-install-recommends clang "
                "libclang-rt-14-dev)")
    workdir.mkdir(parents=True, exist_ok=True)
    probe = workdir / "libfuzzer_probe.c"
    probe.write_text("#include <stddef.h>\n#include <stdint.h>\n"
                     "int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);\n"
                     "int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {\n"
                     "    (void)data; (void)size; return 0;\n}\n")
    binary = workdir / "libfuzzer_probe"
    result = subprocess.run([cc, *LIBFUZZER_FLAGS, str(probe), "-o", str(binary)],
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return (f"{cc} cannot link -fsanitize=fuzzer (Debian: apt-get install "
                f"libclang-rt-14-dev): {result.stderr.strip()[-300:]}")
    result = subprocess.run([str(binary), "-runs=1"], capture_output=True, text=True, check=False,
                            env=sanitizer_env(), timeout=60)
    if result.returncode != 0:
        return f"the libFuzzer runtime does not start: {result.stderr.strip()[-300:]}"
    return None


def _compile(command: list[str]) -> None:
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise BuildError(f"compiling the fuzzer failed:\n{' '.join(command)}\n{result.stderr}")


def _sources(spec: ModelSpec, workdir: Path, edition: int = 2) -> tuple[list[str], list[str]]:
    """(include flags, C files) of the harness and the model's staged sources."""
    harness, layer = HARNESSES[edition]
    staged = workdir / f"{spec.identifier}-fmi{edition}-sources"
    if staged.exists():
        shutil.rmtree(staged)
    c_files = stage_sources(spec, staged, layer)
    includes = ["-I", str(staged), "-I", str(fmi_headers_dir())]
    return includes, [*(str(staged / name) for name in c_files), str(harness)]


def _suffix(edition: int) -> str:
    return "" if edition == 2 else f"_fmi{edition}"


def label(spec: ModelSpec, edition: int = 2) -> str:
    """How the summary line names the model: ``NGDrift`` or ``NGDrift (FMI 3.0)``."""
    return spec.identifier if edition == 2 else f"{spec.identifier} (FMI {edition}.0)"


def build_libfuzzer(spec: ModelSpec, workdir: Path, edition: int = 2) -> Path:
    """The libFuzzer binary of ``spec`` (clang, ASan + UBSan), in ``workdir``."""
    cc = clang()
    if cc is None:
        raise BuildError("clang is not installed")
    includes, files = _sources(spec, workdir, edition)
    output = workdir / f"fuzz_{spec.identifier}{_suffix(edition)}_libfuzzer"
    _compile([cc, *BASE_FLAGS, *WARNINGS, *LIBFUZZER_FLAGS, *includes, *files, "-o", str(output),
              "-lm"])
    return output


def build_standalone(spec: ModelSpec, workdir: Path, edition: int = 2) -> Path:
    """The standalone random driver of ``spec`` (system compiler, ASan + UBSan), in ``workdir``."""
    includes, files = _sources(spec, workdir, edition)
    output = workdir / f"fuzz_{spec.identifier}{_suffix(edition)}_standalone"
    _compile([compiler(), *BASE_FLAGS, *WARNINGS, *SANITIZERS, "-DFUZZ_STANDALONE", *includes,
              *files, "-o", str(output), "-lm"])
    return output


def run_libfuzzer(binary: Path, runs: int, artifacts: Path, seconds: float | None = None,
                  corpus: Path | None = None, seed: int | None = None,
                  timeout: int = DEFAULT_TIMEOUT) -> FuzzResult:
    """Runs the libFuzzer target for ``runs`` inputs (or ``seconds``); stops at a crash."""
    artifacts.mkdir(parents=True, exist_ok=True)
    command = [str(binary), f"-runs={runs}", f"-timeout={timeout}", "-print_final_stats=1",
               f"-artifact_prefix={artifacts}{os.sep}"]
    if seconds:
        command.append(f"-max_total_time={max(1, round(seconds))}")
    if seed is not None:
        command.append(f"-seed={seed}")
    if corpus is not None:
        corpus.mkdir(parents=True, exist_ok=True)
        command.append(str(corpus))
    start = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, check=False,
                            env=sanitizer_env(), cwd=artifacts)
    elapsed = time.monotonic() - start
    log = result.stderr + result.stdout
    status = _STATUS_LINE.findall(log)
    executed = _EXECUTED.search(log)
    found = [Path(path) for path in _ARTIFACT.findall(log)]
    crashed = result.returncode != 0 or bool(found)
    last = status[-1] if status else None
    return FuzzResult(
        driver="libFuzzer", returncode=result.returncode,
        executions=int(executed[1]) if executed else int(last[0]) if last else 0,
        seconds=elapsed, crashes=int(crashed), coverage=int(last[1]) if last else None,
        features=int(last[2]) if last else None, corpus=int(last[3]) if last else None,
        artifacts=found, log=log)


def run_standalone(binary: Path, runs: int, workdir: Path, seed: int = 1,
                   seconds: float | None = None, batch: int = 2000,
                   timeout: int = DEFAULT_TIMEOUT) -> FuzzResult:
    """Runs the standalone driver: ``runs`` pseudo-random inputs in batches of new seeds,
    or until ``seconds`` have passed; stops at a crash. An input that runs longer than
    ``timeout`` seconds aborts the driver as a hang."""
    workdir.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    done, logs, returncode = 0, [], 0
    batch_seed = seed
    while done < runs and not (seconds and time.monotonic() - start >= seconds):
        n = min(batch, runs - done)
        result = subprocess.run([str(binary), str(n), str(batch_seed), str(timeout)],
                                capture_output=True, text=True, check=False,
                                env=sanitizer_env(), cwd=workdir)
        logs.append(result.stdout + result.stderr)
        summary = _SUMMARY.search(result.stdout)
        if result.returncode != 0 or summary is None or summary[2] != "0":
            returncode = result.returncode or 1
            break
        done += int(summary[1])
        batch_seed += 1
    found = sorted(workdir.glob("fuzz-crash-*"))
    return FuzzResult(driver="standalone", returncode=returncode, executions=done,
                      seconds=time.monotonic() - start, crashes=int(returncode != 0),
                      artifacts=found, log="".join(logs))


def _report_crash(model: str, result: FuzzResult, binary: Path, keep: Path) -> None:
    lines = result.log.strip().splitlines()
    interesting = [i for i, line in enumerate(lines)
                   if "ERROR:" in line or "INVARIANT VIOLATED" in line or "runtime error" in line
                   or line.startswith("TIMEOUT:")]
    first = interesting[0] if interesting else max(0, len(lines) - 60)
    print(f"--- {model}: the report ---", *lines[first:first + 80], sep="\n")
    keep.mkdir(parents=True, exist_ok=True)
    kept_binary = keep / binary.name
    shutil.copy2(binary, kept_binary)
    for artifact in result.artifacts:
        if artifact.exists():
            target = keep / artifact.name
            shutil.copyfile(artifact, target)
            print(f"input kept in {target}")
            print(f"replay (every call traced): FUZZ_TRACE=1 {kept_binary} {target}")


def fuzz_model(spec: ModelSpec, args: argparse.Namespace, workdir: Path, reason: str | None) -> int:
    """Builds and runs the fuzzer of one model; prints its summary. Returns 0, 1 (crash) or 2."""
    edition = args.edition
    name = f"{spec.identifier}{_suffix(edition)}"
    keep = Path.cwd() / "fuzz-artifacts" / name
    try:
        if reason is None:
            binary = build_libfuzzer(spec, workdir, edition)
            corpus = args.corpus / name if args.corpus else None
            result = run_libfuzzer(binary, args.runs, workdir / f"{name}-artifacts",
                                   args.seconds, corpus, args.seed, args.timeout)
        else:
            binary = build_standalone(spec, workdir, edition)
            result = run_standalone(binary, args.runs, workdir / f"{name}-run",
                                    args.seed if args.seed is not None else 1, args.seconds,
                                    timeout=args.timeout)
    except BuildError as error:
        print(f"{label(spec, edition)}: {error}", file=sys.stderr)
        return 2
    print(result.summary(label(spec, edition)), flush=True)
    if result.crashes:
        _report_crash(label(spec, edition), result, binary, keep)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python tests/fuzz.py``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", action="append", choices=sorted(MODELS),
                        help="fuzz this model (repeatable; default: every built model)")
    parser.add_argument("--runs", type=int, default=100_000,
                        help="inputs (sequences of calls) per model (default 100000)")
    parser.add_argument("--seconds", type=float, default=None,
                        help="stop each model after this many seconds")
    parser.add_argument("--corpus", type=Path, default=None,
                        help="keep and reuse libFuzzer's corpus in DIR/<Model>")
    parser.add_argument("--seed", type=int, default=None,
                        help="random seed (libFuzzer -seed; standalone driver: first seed)")
    parser.add_argument("--timeout", type=int, default=DEFAULT_TIMEOUT,
                        help=f"seconds per input before it counts as a hang "
                             f"(default {DEFAULT_TIMEOUT})")
    parser.add_argument("--edition", type=int, choices=sorted(HARNESSES), default=2,
                        help="the FMI edition to fuzz: 2 (dist/*.fmu, default) or 3 "
                             "(dist/fmi3/*.fmu)")
    parser.add_argument("--standalone", action="store_true",
                        help="use the standalone driver even when libFuzzer is available")
    parser.add_argument("--workdir", type=Path, default=None,
                        help="build here and keep the binaries (default: a temporary folder)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    models = args.model or sorted(MODELS)
    with tempfile.TemporaryDirectory(prefix="ngfmu-fuzz-") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        if args.standalone:
            reason = "--standalone"
        else:
            reason = libfuzzer_unavailable(workdir / "probe")
            if reason is not None:
                print(f"libFuzzer is not available: {reason}\nfalling back to the standalone "
                      f"driver built with {compiler()} and ASan + UBSan (pseudo-random inputs, "
                      f"no coverage guidance)", flush=True)
        if reason is not None and args.corpus:
            print("note: --corpus is ignored by the standalone driver", flush=True)
        codes = [fuzz_model(MODELS[name], args, workdir, reason) for name in models]
    return max(codes)


if __name__ == "__main__":
    sys.exit(main())
