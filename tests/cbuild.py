"""The tests' C programs (tests/c/) and the firmware's portable C, built and run from tests:
on the host with strict warnings, for the ATmega328P with avr-gcc and run in simavr
(emlearn-style: the board's numerics checked on every run), or on the host against
libsimavr (tests/test_firmware.py's harness).

The C decision of the SVM (firmware/lib/floorclass/svm.c) is run here too, on the host
and in simavr: tests/test_svm_c.py and tests/test_default_model.py both check it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware" / "lib" / "floorclass"
TEST_C = ROOT / "tests" / "c"  # the tests' C programs and what they share
HOST_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
AVR_FLAGS = ("-mmcu=atmega328p", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror")
# gnu99, not -pedantic c99: simavr's headers use zero-length arrays (as hil/Makefile).
SIMAVR_FLAGS = ("-std=gnu99", "-Wall", "-Wextra", "-Werror", "-O2")
SIMAVR_INCLUDE = Path("/usr/include/simavr")

HAVE_GCC = shutil.which("gcc") is not None
HAVE_AVR = shutil.which("avr-gcc") is not None and shutil.which("avr-size") is not None
HAVE_SIMAVR = HAVE_AVR and shutil.which("simavr") is not None  # the simavr program
HAVE_LIBSIMAVR = HAVE_GCC and (SIMAVR_INCLUDE / "sim_avr.h").is_file()  # to build against

N_AVR_POINTS = 200  # points classified per SVM run in simavr


@dataclass(frozen=True)
class Toolchain:
    """A compiler, its flags, more include directories and the libraries to link."""

    compiler: str
    flags: tuple[str, ...]
    includes: tuple[Path, ...] = ()
    libraries: tuple[str, ...] = ("m",)


HOST = Toolchain("gcc", HOST_FLAGS)
AVR = Toolchain("avr-gcc", AVR_FLAGS)
LIBSIMAVR = Toolchain("gcc", SIMAVR_FLAGS, (SIMAVR_INCLUDE,), ("simavr", "elf", "m"))


def _run_compiler(command: list[str]) -> str:
    proc = subprocess.run(command, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(command)}\n{proc.stdout}{proc.stderr}", pytrace=False)
    return proc.stdout


def _compile_command(
    toolchain: Toolchain, includes: Sequence[Path], defines: Sequence[str]
) -> list[str]:
    return [
        toolchain.compiler,
        *toolchain.flags,
        *(f"-D{d}" for d in defines),
        *(f"-I{d}" for d in (FIRMWARE, TEST_C, *toolchain.includes, *includes)),
    ]


def build_c(
    out: Path,
    sources: Sequence[Path],
    *,
    avr: bool = False,
    toolchain: Toolchain | None = None,
    includes: Sequence[Path] = (),
    defines: Sequence[str] = (),
) -> Path:
    """Compile and link ``sources`` into ``out`` with ``toolchain`` (default :data:`HOST`,
    or :data:`AVR` with ``avr=True``); firmware/lib/floorclass and tests/c are on the
    include path. A compiler error fails the calling test with the compiler's output."""
    chosen = toolchain or (AVR if avr else HOST)
    _run_compiler(
        [
            *_compile_command(chosen, includes, defines),
            *(str(s) for s in sources),
            *(f"-l{lib}" for lib in chosen.libraries),
            "-o",
            str(out),
        ]
    )
    return out


def host_assembly(source: Path, *, includes: Sequence[Path] = ()) -> str:
    """The host compiler's assembly of ``source`` (the :data:`HOST` flags, -O2)."""
    return _run_compiler([*_compile_command(HOST, includes, ()), "-S", "-o", "-", str(source)])


def write_points_header(path: Path, bits: np.ndarray) -> Path:
    """``points.h`` for an AVR driver: ``points[N_POINTS][k]``, float32 bit patterns (n, k)
    in flash (PROGMEM), for input sets too many for the ATmega328P's 2 KB of RAM."""
    rows = ",\n".join("{" + ", ".join(f"0x{v:08x}UL" for v in row) + "}" for row in bits)
    path.write_text(
        f"#define N_POINTS {len(bits)}u\n"
        f"static const uint32_t points[N_POINTS][{bits.shape[1]}] PROGMEM = {{\n{rows}\n}};\n",
        encoding="utf-8",
    )
    return path


def run_avr(elf: Path) -> str:
    """What an AVR driver printed on USART0 in simavr (ATmega328P, 16 MHz), with simavr's
    own messages: the drivers end in sleep with interrupts off, which ends the run."""
    run = subprocess.run(
        ["simavr", "-m", "atmega328p", "-f", "16000000", str(elf)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    return run.stdout + run.stderr


# ---- the SVM decision (svm.c) on a model header ----------------------------------------
def svm_classify_host(
    header: str, x: np.ndarray, tmp: Path, *, float_acc: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The host build (tests/c/svm_host.c) with the double or the firmware's float
    accumulator: class index (n,) and the pair sums (n, pairs) of each point."""
    (tmp / "model.h").write_text(header, encoding="utf-8")
    exe = tmp / ("driver_float" if float_acc else "driver_double")
    build_c(
        exe,
        [TEST_C / "svm_host.c", FIRMWARE / "svm.c"],
        includes=[tmp],
        defines=[f"FC_SVM_ACC_FLOAT={int(float_acc)}"],
    )
    bits = np.ascontiguousarray(x, dtype=np.float32).view(np.uint32)
    stdin = f"{len(x)}\n" + "\n".join(" ".join(f"{v:08x}" for v in row) for row in bits) + "\n"
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    rows = [line.split() for line in out.stdout.splitlines()]
    index = np.array([int(r[0]) for r in rows])
    sums = np.array([[float.fromhex(t) for t in r[1:]] for r in rows])
    return index, sums


def svm_classify_avr(header: str, x: np.ndarray, tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    """The AVR build (tests/c/svm_avr.c: avr-gcc -Os, float arithmetic) run in simavr:
    class index and pair sums."""
    write_points_header(tmp / "points.h", np.ascontiguousarray(x, dtype=np.float32).view(np.uint32))
    (tmp / "model.h").write_text(header, encoding="utf-8")
    elf = build_c(
        tmp / "avr.elf", [TEST_C / "svm_avr.c", FIRMWARE / "svm.c"], avr=True, includes=[tmp]
    )
    output = run_avr(elf)
    found = re.findall(r"R([0-9a-f]{8})((?: [0-9a-f]{8})+)", output)
    assert len(found) == len(x), output[-500:]
    index = np.array([int(c, 16) for c, _ in found])
    sums = np.array([[int(t, 16) for t in s.split()] for _, s in found], dtype=np.uint32)
    return index, sums.view(np.float32)
