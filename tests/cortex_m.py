"""The embedded export built for Cortex-M and run bare-metal under QEMU (tests/c/cortex_m/):
what the tests of the export and its benchmark share."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

from conftest import ROOT
from cosim.export.embedded import COMPILE_FLAGS

HARNESS = ROOT / "tests" / "c" / "cortex_m"
ARM = shutil.which("arm-none-eabi-gcc")
QEMU = shutil.which("qemu-system-arm")
# name -> (QEMU machine, compiler flags of the core and its FPU, the number type)
TARGETS = {
    "M7 double": ("mps2-an500", ["-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard"], "double"),
    "M7 float": ("mps2-an500", ["-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard"], "float"),
    "M4F float": ("mps2-an386", ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"], "float"),
}
INSTALL = ("apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm (as .ci/run does)")


def missing() -> str | None:
    """Why the Cortex-M builds cannot run here, or None."""
    if ARM is None or QEMU is None:
        return f"the Cortex-M runs need the Arm bare-metal compiler and QEMU: {INSTALL}"
    return None


def as_real(values, precision: str) -> np.ndarray:
    """``values`` in the export's number type (as float64 holding them exactly)."""
    return np.asarray(values, dtype=np.float32 if precision == "float" else np.float64).astype(float)


def input_header(me, w1, precision: str) -> str:
    """input.h: the samples as constants of the export's number type, exactly."""
    def literal(v: float) -> str:
        return float(np.float32(v)).hex() + "f" if precision == "float" else float(v).hex()

    def array(name, values):
        return f"static const mnekf_real {name}[N_SAMPLES] = {{\n" + ",\n".join(literal(v) for v in values) + "\n};\n"

    return (f'#include "mnekf_embedded.h"\n#define N_SAMPLES {len(me)}\n' + array("ME", me) + array("W1", w1))


def build(export: Path, target: str, me, w1, out: Path, bench: bool = False, extra: tuple = ()) -> Path:
    """The export with the harness and the samples, compiled (each source to its own object in
    ``out``, so that the map, ``image.map``, names them) and linked for ``target``: the ELF."""
    machine, core, precision = TARGETS[target]
    out.mkdir(parents=True, exist_ok=True)
    (out / "input.h").write_text(input_header(me, w1, precision))
    flags = ["-mthumb", *core, *COMPILE_FLAGS, "-Wall", "-Wextra", "-Werror", "-ffunction-sections",
             "-fdata-sections", *(["-DBENCH"] if bench else []), *extra, f"-I{export}", f"-I{HARNESS}", f"-I{out}"]
    objects = []
    for source in (HARNESS / "startup.c", HARNESS / "semihost.c", HARNESS / "harness.c", export / "mnekf_embedded.c"):
        objects.append(out / (source.stem + ".o"))
        _compiler([ARM, *flags, "-c", source, "-o", objects[-1]], target)
    elf = out / "image.elf"
    _compiler([ARM, "-mthumb", *core, "-nostartfiles", "-T", HARNESS / "cortex_m.ld", "-Wl,--gc-sections",
               f"-Wl,-Map={out / 'image.map'}", *objects, "-lm", "-lc", "-lgcc", "-o", elf], target)
    return elf


def _compiler(command: list, target: str) -> None:
    completed = subprocess.run([str(c) for c in command], capture_output=True, text=True)
    if completed.returncode != 0:
        raise AssertionError(f"the {target} build failed:\n{completed.stderr[-3000:]}")


def run(elf: Path, target: str, plugin: list[str] | None = None, timeout: float = 600) -> str:
    """What the image writes under QEMU (it must exit with status 0)."""
    machine = TARGETS[target][0]
    command = [QEMU, "-M", machine, "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    if plugin:
        command += ["-plugin", ",".join(plugin), "-d", "plugin"]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if completed.returncode != 0:
        raise AssertionError(f"{target} under QEMU exited with {completed.returncode}: "
                             f"{(completed.stdout + completed.stderr)[-2000:]}")
    return completed.stdout + completed.stderr


def columns_of(text: str, precision: str) -> np.ndarray:
    """The harness's lines of hexadecimal bits as an array ``(samples, columns)``."""
    rows = [line.split() for line in text.splitlines() if line and not line.startswith(("stack", "steps"))]
    bits = np.array([[int(v, 16) for v in row] for row in rows], dtype=np.uint64)
    unsigned = bits.astype(np.uint32 if precision == "float" else np.uint64)
    return unsigned.view(np.float32 if precision == "float" else np.float64).astype(float)


def footprint(image_map: Path) -> dict[str, int]:
    """Bytes of text (code and constants), data and bss the export takes in the linked image
    (its object and what it pulls from the C library, libm and libgcc; not the harness and its
    samples), from the linker's map: the input sections kept, after "Linker script and memory map"."""
    lines = image_map.read_text().split("Linker script and memory map", 1)[1].splitlines()
    sizes = {"text": 0, "data": 0, "bss": 0}
    pending = None
    for line in lines:
        parts = line.split()
        if line.startswith(" .") or line.startswith(" COMMON"):
            pending = parts[0]
            parts = parts[1:]
        elif not (pending and line.startswith("      ") and parts and parts[0].startswith("0x")):
            pending = None
            continue
        if pending is None or len(parts) < 3 or not parts[1].startswith("0x"):
            continue
        name, size, source = pending, int(parts[1], 16), " ".join(parts[2:])
        pending = None
        if not (source.endswith("mnekf_embedded.o") or ".a(" in source):
            continue
        kind = ("text" if name.startswith((".text", ".rodata")) else "data" if name.startswith(".data")
                else "bss" if name.startswith((".bss", "COMMON")) else None)
        if kind:
            sizes[kind] += size
    return sizes


def symbols(elf: Path) -> dict[str, int]:
    """The ELF's symbols and their addresses (a Thumb function's without its mode bit)."""
    text = subprocess.run([ARM.replace("gcc", "nm"), str(elf)], capture_output=True, text=True, check=True).stdout
    return {parts[2]: int(parts[0], 16) & ~1 for parts in (line.split() for line in text.splitlines()) if len(parts) == 3}
