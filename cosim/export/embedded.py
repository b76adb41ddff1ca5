"""The scenario's estimator as C sources for a drive's controller (``--kind embedded``).

A folder a firmware engineer adds to a project: the project's one kernel
(``estimators/native/kernel.c``, as ``mnekf_kernel.inc``) and one generated translation unit,
``mnekf_embedded.c``, holding

- the estimator's settings as constants, exactly those the in-process native estimator hands
  the kernel (:meth:`estimators.base.MultipleModelEstimator.kernel_image`), rounded to the
  export's number type;
- its whole state in static storage (no malloc), sized and started as the layout declares it
  (:mod:`estimators.layout`);
- one API (``mnekf_embedded.h``): ``mnekf_embedded_init``, ``mnekf_embedded_step`` once a
  sample, ``mnekf_embedded_read`` for the columns of the last sample, ``mnekf_embedded_reset``.

``mnekf_config.h`` fixes the number type (``--precision``) and the features at compile time
(``MNEKF_FIXED_*``, see the kernel): what the scenario does not use is not compiled in. A
host example and a README with the export's memory come with it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

import estimators.native as native
from estimators.layout import STRUCTS, Nested, leaves
from estimators.results import block_size

from .estimator_fmu import DISCRETISATION_CODES, NATIVE_DIR, EstimatorSettings, ExportError

PRECISIONS = ("float", "double")
MARK = ".mnekf-embedded"  # the manifest that says cosim wrote the folder, and which files
KERNEL_SOURCES = {"kernel.h": "kernel.h", "layout.h": "layout.h", "real.h": "real.h", "constants.h": "constants.h",
                  "zoh_closed_form.h": "zoh_closed_form.h",
                  # not a .c: an IDE that compiles every .c of a folder must not compile it twice
                  "mnekf_kernel.inc": "kernel.c"}
SIZES = {"float": 4, "double": 8}
# the record of one sample, in the order of estimators.native.binding.Record
RECORD_PARTS = ("x", "T2", "members", "P_diag", "weights", "scores", "innovations")


@dataclass(frozen=True)
class Export:
    """What :func:`generate` makes: the files (name -> text) and the static storage's bytes."""

    files: dict[str, str]
    storage_bytes: int
    columns: list[str]


def _literal(value: float, precision: str) -> str:
    """A C literal of ``value`` in the export's number type: exact (the shortest repr of a
    double reads back to it; a float as its exact hexadecimal value)."""
    value = float(value)
    if not np.isfinite(value):
        raise ExportError(f"a setting is {value}: an embedded export needs finite settings")
    if precision == "double":
        text = repr(value)
        return text if any(c in text for c in ".e") else text + ".0"
    return float(np.float32(value)).hex() + "f"


def _struct_initialiser(struct, precision: str) -> list[str]:
    """Designated initialisers of every field of the cffi struct ``struct``."""
    from estimators.native import ffi

    lines = []
    for name, field in ffi.typeof(struct).item.fields:
        value = getattr(struct, name)
        kind = field.type
        if kind.kind == "array":
            values = list(value)
            numbers = (str(int(v)) for v in values) if kind.item.cname == "int" else \
                (_literal(v, precision) for v in values)
            lines += [f"    .{name} = {{", *_wrapped(list(numbers), " " * 8), "    },"]
        elif kind.cname == "int":
            lines.append(f"    .{name} = {int(value)},")
        else:
            lines.append(f"    .{name} = {_literal(value, precision)},")
    return lines


def _settings_c(image, precision: str) -> list[str]:
    out = ["/* The settings: those the in-process native estimator hands the kernel. */"]
    for struct, name, value in (("mnekf_filter", "FILTER", image.filter), ("mnekf_layer", "LAYER", image.layer),
                                ("mnekf_detection", "DETECTION", image.detection),
                                ("mnekf_load_steps", "LOAD_STEP_TEST", image.load_steps)):
        if value is not None:
            out += [f"static const {struct} {name} = {{", *_struct_initialiser(value, precision), "};", ""]
    return out


# arrays of the bank only a feature uses (kernel.c: what OPENED and HOLDING guard)
FEATURE_ARRAYS = {("mnekf_bank", "E"): "opening", ("mnekf_bank", "age"): "opening", ("mnekf_bank", "walk"): "opening",
                  ("mnekf_bank", "likelihood"): "lost_members", ("mnekf_bank", "held"): "lost_members"}


def _wrapped(values: list[str], indent: str = "    ", width: int = 100) -> list[str]:
    """``values`` as comma-separated lines of at most ``width`` characters."""
    lines, line = [], indent
    for k, value in enumerate(values):
        text = value + ("," if k < len(values) - 1 else "")
        if len(line) + len(text) + 1 > width and line.strip():
            lines.append(line.rstrip())
            line = indent
        line += text + " "
    lines.append(line.rstrip())
    return lines


def _storage_c(image, precision: str, record_size: int, used) -> tuple[list[str], list[str], int, list]:
    """The static arrays of the state and the record, the statements of init that bind the
    kernel's structs onto them and start them, the arrays' values, and those holding sample
    numbers (name, size)."""
    fields = {"mnekf_bank": "bank", "mnekf_detector": "detector", "mnekf_loads": "loads", "mnekf_inputs": "inputs"}
    declarations, start, count = ["/* The state, in static storage (estimators/layout.py). */"], [], 0
    samples = []  # (name, size) of the arrays that hold sample numbers
    for struct, (dims, arrays) in image.state.items():
        target = f"e->{fields[struct]}"
        start += [f"    {target}.{dim} = {int(dims[dim])};" for dim in STRUCTS[struct].dims]
        for nested in (f for f in STRUCTS[struct].fields if isinstance(f, Nested)):
            start += [f"    {target}.{nested.name}.{dim} = {int(dims[dim])};" for dim in STRUCTS[nested.struct].dims]
        for path, array, shape in leaves(struct, dims):
            values = np.asarray(arrays[path], dtype=float).reshape(-1)
            size = int(np.prod(shape))
            if size == 0 or not used(struct, path):
                continue  # the kernel compiled without the feature never touches it: no storage
            name = f"{fields[struct]}_{path.replace('.', '_')}"
            count += size
            if array.sample:
                samples.append((name, size))
            declarations.append(f"static mnekf_real {name}[{size}];")
            start.append(f"    {target}.{path} = {name};")
            if np.all(values == values[0]):
                if values[0] == 0.0:
                    start.append(f"    memset({name}, 0, sizeof {name});")
                else:
                    start.append(f"    for (i = 0; i < {size}; i++) {name}[i] = {_literal(values[0], precision)};")
            else:
                constant = name.upper() + "_START"
                declarations += [f"static const mnekf_real {constant}[{size}] = {{",
                                 *_wrapped([_literal(v, precision) for v in values]), "};"]
                start.append(f"    memcpy({name}, {constant}, sizeof {name});")
    declarations.append(f"static mnekf_real record[{record_size}]; /* the last sample's estimate */")
    count += record_size
    return declarations, start, count, samples


def _record_c(n: int, states: int) -> list[str]:
    sizes = {"x": states, "T2": 1, "members": states * n, "P_diag": states * n, "weights": n, "scores": n,
             "innovations": n}
    lines, offset = [], 0
    for part in RECORD_PARTS:
        lines.append(f"    online.record.{part} = record + {offset};")
        offset += sizes[part]
    lines.append("    memset(record, 0, sizeof record);")
    return lines


# The time origin moves on by at most this many samples at a time, and the count stays below
# twice it: sample numbers exact in float (2^24) and in a 32-bit long.
MAX_SHIFT = 2 ** 22


def period(image) -> int:
    """The samples after which every counter the state cycles with is back where it was: the
    delay line's slot (sample mod delay), the change test's hypothesis slot (sample / spacing
    mod slots), ring and checks that T2 settled, the load-step test's slot (sample mod its
    window) and ring."""
    cycles = [int(image.filter.delay) or 1]
    if image.detection is not None:
        dims = image.state["mnekf_detector"][0]
        cycles += [int(image.detection.spacing) * int(dims["slots"]), int(dims.get("ring", 0)) or 1,
                   int(image.detection.settled_check)]
    if image.load_steps is not None:
        dims = image.state["mnekf_loads"][0]
        cycles += [int(dims["slots"]), int(dims.get("ring", 0)) or 1, int(image.load_steps.window)]
    p = int(np.lcm.reduce(cycles))
    if p > MAX_SHIFT:
        raise ExportError(f"the estimator's state cycles over {p} samples: more than an embedded export keeps exact")
    return p


def _origin_c(image, samples: list) -> list[str]:
    """shift_origin: sample numbers counted from MNEKF_EMBEDDED_SHIFT samples later."""
    p = period(image)
    lines = [
        "/* A drive runs for days: once the sample count reaches twice MNEKF_EMBEDDED_SHIFT, the time",
        " * origin moves on by that many samples, so that sample numbers stay exact in the number type",
        " * (below 2^24 in float) and in a 32-bit long. The shift is a multiple of every period the",
        " * state cycles with (MNEKF_EMBEDDED_PERIOD: the delay line's, the tests' hypothesis slots' and",
        " * rings', the checks that T2 settled), and of more samples than a hypothesis lives: the estimate",
        " * does not change by a bit.",
        " * A sample number older than the shift (a detection long ago) becomes 0, still long ago. */",
        f"#define MNEKF_EMBEDDED_PERIOD {p}L",
        "#ifndef MNEKF_EMBEDDED_SHIFT",
        f"#define MNEKF_EMBEDDED_SHIFT ({MAX_SHIFT // p}L * MNEKF_EMBEDDED_PERIOD)",
        "#endif",
        "",
        "static void shift_origin(void)",
        "{",
        "    mnekf_estimator *e = &online.estimator;",
        "    const mnekf_real shift = (mnekf_real)MNEKF_EMBEDDED_SHIFT;",
    ]
    if samples:
        lines.append("    int i;")
    for name, size in samples:
        lines += [f"    for (i = 0; i < {size}; i++)",
                  f"        if ({name}[i] >= 0) {name}[i] = {name}[i] >= shift ? {name}[i] - shift : 0;"]
    lines += [
        "    if (e->found_at >= 0) e->found_at = e->found_at >= MNEKF_EMBEDDED_SHIFT ? e->found_at - MNEKF_EMBEDDED_SHIFT : 0;",
        "    e->sample -= MNEKF_EMBEDDED_SHIFT;",
        "    (void)shift;",
        "}",
        ""]
    return lines


def _config_h(settings: EstimatorSettings, precision: str) -> str:
    s = settings
    features = {
        "JOINT": (int(s.joint), "1: the shaft is identified (psi a state)"),
        "MOTOR": (int(s.motor), "1: T1 is identified (1/T1 a state)"),
        "DISCRETISATION": (DISCRETISATION_CODES[s.discretisation], "0 euler, 1 substeps, 2 zoh"),
        "OPENED": (int(s.opening is not None), "1: the walk of 1/T2 opened while a member is young"),
        "DELAY": (int(s.delay), "samples w1 lags me"),
        "LAGGED": (int(s.torque_lag > 0.0), "1: a current loop between me and the torque"),
        "AVERAGED": (int(s.speed == "averaged"), "1: w1 is the speed's mean over the sample (an encoder)"),
        "HOLDING": (int(s.lost_members is not None), "1: members left behind held at weight 0"),
        "DETECTING": (int(s.changes is not None), "1: the change test (changes: detect)"),
        "LOAD_STEPS": (int(s.load_steps is not None), "1: the load-step test"),
    }
    number = (["#ifndef MNEKF_FLOAT", "#define MNEKF_FLOAT 1", "#endif"] if precision == "float" else
              ["#ifdef MNEKF_FLOAT", '#error "this export computes in double: export again with --precision float"',
               "#endif"])
    return "\n".join([
        f"/* The number type and the features of the exported estimator {s.name}; generated by",
        " * cosim export-estimator --kind embedded: export again rather than edit. */",
        "#ifndef MNEKF_CONFIG_H", "#define MNEKF_CONFIG_H", "",
        f"/* mnekf_real is {precision} (real.h) */", *number, "",
        "/* what the kernel compiles in (kernel.c: MNEKF_FIXED_*) */",
        *(f"#define MNEKF_FIXED_{name} {value} /* {text} */" for name, (value, text) in features.items()),
        "", "#endif", ""])


def _api_h(settings: EstimatorSettings, columns: list[str], members: int) -> str:
    fused = [c for c in columns if c.count(".") == 1]
    member_columns = [c.split(".", 2)[2] for c in columns if c.startswith(f"{settings.name}.NEKF1.")]
    first_member = columns.index(f"{settings.name}.NEKF1.{member_columns[0]}") if member_columns else len(columns)
    lines = [
        f"/* The estimator {settings.name} on a drive's controller: {members} NEKF member(s), identifying "
        f"{', '.join(settings.identify)},",
        f" * one sample every {settings.Ts:g} s. Generated by cosim export-estimator --kind embedded.",
        " *",
        " * Call mnekf_embedded_init once, then mnekf_embedded_step once a sample with that sample's",
        " * commanded torque me and measured motor speed w1 (per unit, the scenario's base), then read",
        " * the estimate when you need it. No allocation, no I/O; not reentrant (one estimator, in",
        " * static storage). */",
        "#ifndef MNEKF_EMBEDDED_H", "#define MNEKF_EMBEDDED_H", "",
        '#include "mnekf_config.h"', '#include "kernel.h" /* mnekf_real, MNEKF_OK and the reasons of a divergence */',
        "",
        "#ifdef __cplusplus /* the API has C linkage: a C++ firmware calls the C build of mnekf_embedded.c */",
        'extern "C" {',
        "#endif",
        "",
        f"#define MNEKF_EMBEDDED_MEMBERS {members}",
        f"#define MNEKF_EMBEDDED_TS {settings.Ts!r} /* s, the sampling time the estimator was made for */",
        f"#define MNEKF_EMBEDDED_COLUMNS {len(columns)}",
        "",
        "/* The columns mnekf_embedded_read writes (as cosim's results name them; speeds and torques",
        " * per unit, time constants in s): the fused estimate (Eq. 14) first, */",
        *(f"#define MNEKF_EMBEDDED_{c.split('.', 1)[1].upper()} {columns.index(c)} /* {c} */" for c in fused),
    ]
    if member_columns:
        lines += ["/* then per member i (0-based) these, at MNEKF_EMBEDDED_MEMBER(i, MNEKF_EMBEDDED_MEMBER_T2) and so on, */",
                  f"#define MNEKF_EMBEDDED_MEMBER(i, column) ({first_member} + {len(member_columns)} * (i) + (column))",
                  *(f"#define MNEKF_EMBEDDED_MEMBER_{c.upper()} {k}" for k, c in enumerate(member_columns))]
    if settings.changes is not None:
        lines += ["/* and the change test's flag: 1 a change detected (members corrected), -1 a re-opening, 0 none */",
                  f"#define MNEKF_EMBEDDED_CHANGE {len(columns) - 1}"]
    lines += [
        "",
        "/* The estimator at its start (every member at its initial T2 and P0). */",
        "void mnekf_embedded_init(void);",
        "",
        "/* One sample: MNEKF_OK, or MNEKF_NOT_FINITE / MNEKF_NOT_POSITIVE_DEFINITE where a member",
        " * diverged (its index in *failed if failed is not NULL); then the estimator has stopped and",
        " * every later step returns the same until mnekf_embedded_init. */",
        "int mnekf_embedded_step(mnekf_real me, mnekf_real w1, int *failed);",
        "",
        "/* The last sample's estimate into columns[MNEKF_EMBEDDED_COLUMNS]; 0 (and nothing written)",
        " * before the first sample, 1 after. */",
        "int mnekf_embedded_read(mnekf_real *columns);",
        "",
        "/* Member i (0-based) back to its initial T2 and P0 at the next sample (an announced change",
        " * of the load, as the paper's reset scheme does). */",
        "void mnekf_embedded_reset(int member);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "", "#endif", ""]
    return "\n".join(lines)


def _embedded_c(settings: EstimatorSettings, image, precision: str) -> tuple[str, int]:
    n, states = settings.n, settings.states
    features = {"opening": settings.opening is not None, "lost_members": settings.lost_members is not None}
    declarations, start, count, samples = _storage_c(
        image, precision, block_size(n, states),
        lambda struct, path: features.get(FEATURE_ARRAYS.get((struct, path)), True))
    lines = [
        f"/* The estimator {settings.name} for a drive's controller; generated by cosim export-estimator",
        " * --kind embedded. One translation unit: the settings, the static state, the API and the",
        " * kernel. Export again rather than edit. */",
        '#include "mnekf_embedded.h"',
        "",
        "#include <math.h>",
        "#include <string.h>",
        "",
        '#include "mnekf_kernel.inc"',
        "",
        *_settings_c(image, precision),
        *declarations,
        "static mnekf_online online;",
        "static int stopped = MNEKF_OK; /* the reason the estimator stopped, or MNEKF_OK */",
        "",
        *_origin_c(image, samples),
        "void mnekf_embedded_init(void)",
        "{",
        "    mnekf_estimator *e = &online.estimator;",
        "    int i;",
        "    memset(&online, 0, sizeof online);",
        "    e->filter = &FILTER;",
        "    e->layer = &LAYER;",
        "    e->detection = " + ("&DETECTION;" if image.detection is not None else "0;"),
        "    e->load_steps = " + ("&LOAD_STEP_TEST;" if image.load_steps is not None else "0;"),
        "    e->runs = 1;",
        f"    e->members = {n};",
        "    e->found_at = -1;",
        "    e->failed = -1;",
        *start,
        *_record_c(n, states),
        f"    online.published = {image.published};",
        "    stopped = MNEKF_OK;",
        "    (void)i;",
        "}",
        "",
        "int mnekf_embedded_step(mnekf_real me, mnekf_real w1, int *failed)",
        "{",
        "    if (stopped == MNEKF_OK) {",
        "        if (online.estimator.sample >= 2 * MNEKF_EMBEDDED_SHIFT) shift_origin();",
        "        const int status = mnekf_online_step(&online, me, w1);",
        "        if (status != MNEKF_OK) stopped = status; /* no innovation window: MNEKF_WINDOW_FULL never comes */",
        "    }",
        "    if (failed) *failed = stopped == MNEKF_OK ? -1 : online.estimator.failed;",
        "    return stopped;",
        "}",
        "",
        "int mnekf_embedded_read(mnekf_real *columns)",
        "{",
        "    if (online.estimator.sample == 0) return 0;",
        "    mnekf_online_columns(&online, columns);",
        "    return 1;",
        "}",
        "",
        "void mnekf_embedded_reset(int member)",
        "{",
        f"    unsigned char mask[{n}] = {{0}};",
        f"    if (member < 0 || member >= {n}) return;",
        "    mask[member] = 1;",
        "    mnekf_reset(&online.estimator, mask);",
        "}",
        "",
    ]
    return "\n".join(lines), count * SIZES[precision]


def _example_c(columns: list[str]) -> str:
    names = ", ".join(f'"{c}"' for c in columns)
    return "\n".join([
        "/* A host example of the exported estimator: reads one sample a line, \"me w1\" (per unit), from",
        " * standard input and writes each sample's columns as CSV (a header of cosim's column names,",
        " * then one row a sample, every value to round-trip precision). Build it with the Makefile. */",
        "#include <stdio.h>",
        "",
        '#include "mnekf_embedded.h"',
        "",
        f"static const char *const NAMES[MNEKF_EMBEDDED_COLUMNS] = {{{names}}};",
        "",
        "int main(void)",
        "{",
        "    double me, w1;",
        "    mnekf_real columns[MNEKF_EMBEDDED_COLUMNS];",
        "    long sample = 0;",
        "    int j, failed;",
        "    mnekf_embedded_init();",
        '    for (j = 0; j < MNEKF_EMBEDDED_COLUMNS; j++) printf("%s%s", j ? "," : "", NAMES[j]);',
        '    printf("\\n");',
        '    while (scanf("%lf %lf", &me, &w1) == 2) {',
        "        const int status = mnekf_embedded_step((mnekf_real)me, (mnekf_real)w1, &failed);",
        "        if (status != MNEKF_OK) {",
        '            fprintf(stderr, "sample %ld: member %d diverged (%s)\\n", sample, failed + 1,',
        '                    status == MNEKF_NOT_FINITE ? "not finite" : "covariance not positive definite");',
        "            return 1;",
        "        }",
        "        mnekf_embedded_read(columns);",
        '        for (j = 0; j < MNEKF_EMBEDDED_COLUMNS; j++) printf("%s%.17g", j ? "," : "", (double)columns[j]);',
        '        printf("\\n");',
        "        sample++;",
        "    }",
        "    return 0;",
        "}",
        ""])


# The flags the export is compiled with besides the target's: C99, no contraction into fused
# multiply-adds (the kernel mirrors its reference operation by operation), square roots without
# errno (an instruction, not a library call). The same for either number type: the kernel has
# no double literal (real.h).
COMPILE_FLAGS = ("-std=c99", "-O3", "-ffp-contract=off", "-fno-math-errno")


def _makefile() -> str:
    return "\n".join([
        "# The host example (make; ./example < samples.txt). In a firmware project, compile",
        "# mnekf_embedded.c alone (it includes the kernel) with the flags below and the target's.",
        "CC ?= cc",
        f"MNEKF_CFLAGS = {' '.join(COMPILE_FLAGS)}",
        "CFLAGS ?= -Wall -Wextra",
        "",
        "example: example.c mnekf_embedded.c mnekf_embedded.h mnekf_config.h mnekf_kernel.inc kernel.h layout.h "
        "real.h constants.h zoh_closed_form.h",
        "\t$(CC) $(MNEKF_CFLAGS) $(CFLAGS) example.c mnekf_embedded.c -lm -o $@",
        "",
        "clean:",
        "\trm -f example",
        ""])


def _readme(settings: EstimatorSettings, precision: str, storage: int, columns: list[str], version: str) -> str:
    s = settings
    features = [f"identifies {', '.join(s.identify)}", f"{s.n} member(s)", f"Ts = {s.Ts:g} s",
                f"discretisation {s.discretisation}"]
    features += [text for on, text in (
        (s.changes is not None, "the change test"), (s.load_steps is not None, "the load-step test"),
        (s.lost_members is not None, "members left behind held at weight 0"),
        (s.opening is not None, "the walk of 1/T2 opened while a member is young"),
        (s.delay > 0, f"a measurement delay of {s.delay} sample(s)"),
        (s.torque_lag > 0, f"a current loop of {s.torque_lag:g} s"),
        (s.speed == "averaged", "an encoder's speed (the mean over the sample)")) if on]
    flags = " ".join(COMPILE_FLAGS)
    return "\n".join([
        f"# {s.name}: the estimator for a drive's controller ({precision})",
        "",
        f"Exported by mnekf-cosim {version} (`cosim export-estimator --kind embedded --precision {precision}`).",
        "Export again rather than edit: every file here is generated, and an export replaces them.",
        "",
        f"The estimator: {'; '.join(features)}.",
        "",
        "## Files",
        "",
        "- `mnekf_embedded.h`: the API (init, step, read, reset) and the column indices.",
        "- `mnekf_embedded.c`: the one file to compile. It holds the settings as constants, the",
        "  state in static storage, and includes the kernel (`mnekf_kernel.inc`).",
        "- `mnekf_config.h`: the number type and the features compiled in.",
        "- `kernel.h`, `layout.h`, `real.h`, `constants.h`, `zoh_closed_form.h`, `mnekf_kernel.inc`:",
        "  the project's estimator kernel.",
        "- `example.c`, `Makefile`: a host example (`make && ./example < samples.txt`, one `me w1`",
        "  pair per line, CSV out).",
        "",
        "## In a firmware project",
        "",
        "Add this folder to the include path and compile `mnekf_embedded.c` with",
        f"`{flags}` and the target's flags (for example",
        "`-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -mthumb`). It calls no malloc, no I/O,",
        "and from the C library only memcpy, memset and sqrt, exp, log, sin, cos"
        + (" (their float versions)" if precision == "float" else "") + ".",
        "Then, in the task that runs every sample:",
        "",
        "```c",
        '#include "mnekf_embedded.h"',
        "",
        "void estimator_start(void) { mnekf_embedded_init(); }",
        "",
        f"void every_sample(mnekf_real me, mnekf_real w1)  /* every {s.Ts:g} s, per unit */",
        "{",
        "    int failed;",
        "    if (mnekf_embedded_step(me, w1, &failed) != MNEKF_OK) {",
        "        /* member `failed` diverged: the estimator has stopped; init again to restart */",
        "    }",
        "}",
        "",
        "mnekf_real load_time_constant(void)  /* the fused T2 (s), when the controller needs it */",
        "{",
        "    mnekf_real columns[MNEKF_EMBEDDED_COLUMNS];",
        "    return mnekf_embedded_read(columns) ? columns[MNEKF_EMBEDDED_T2] : (mnekf_real)0;",
        "}",
        "```",
        "",
        "`-ffp-contract=off` keeps the rounding of cosim's estimator (its results are this export's",
        "to within rounding); contraction into fused multiply-adds is faster on an FPU that has",
        "them and changes only the rounding.",
        "",
        "`mnekf_embedded_reset(i)` puts member i back to its initial T2 (an announced change of the load).",
        "",
        "## Memory",
        "",
        f"Static storage of the state and the last estimate: {storage} bytes of {precision} values,",
        "plus the kernel's structs of pointers (a few hundred bytes). Settings are constants (flash).",
        "What the code costs on Cortex-M (text, stack, instructions a step) is measured for the",
        "shipped template in the documentation (Exporting: the estimator on a drive's controller);",
        "in a clone of the project, `python tests/benchmarks/bench_embedded.py SCENARIO` measures it",
        "for a scenario of yours under QEMU.",
        "",
        "## Columns",
        "",
        "`mnekf_embedded_read` writes these, in this order (per unit; T1, T2, Tc in s):",
        "",
        *(f"{k}. `{c}`" for k, c in enumerate(columns)),
        ""])


def generate(spec, Ts: float, precision: str) -> Export:
    """Every file of the embedded export of the estimator ``spec`` (a scenario's estimator)."""
    if precision not in PRECISIONS:
        raise ExportError(f"--precision: expected float (a single-precision FPU, e.g. Cortex-M4F) or double "
                          f"(a double-precision FPU, e.g. Cortex-M7, or a host), got {precision!r}")
    settings = EstimatorSettings.from_spec(spec, Ts)  # refuses what cannot be exported, with why
    if not native.available():
        raise ExportError(f"an embedded export takes its settings from the native kernel: {native.UNAVAILABLE}")
    estimator = spec.build(Ts)
    image = estimator.kernel_image()
    columns = list(estimator.columns)
    try:
        version = metadata.version("mnekf-cosim")
    except metadata.PackageNotFoundError:
        version = "unknown"
    source, storage = _embedded_c(settings, image, precision)
    files = {"mnekf_config.h": _config_h(settings, precision),
             "mnekf_embedded.h": _api_h(settings, columns, settings.n),
             "mnekf_embedded.c": source,
             "example.c": _example_c(columns),
             "Makefile": _makefile(),
             "README.md": _readme(settings, precision, storage, columns, version)}
    for name, original in KERNEL_SOURCES.items():
        files[name] = (NATIVE_DIR / original).read_text(encoding="utf-8")
    return Export(files=files, storage_bytes=storage, columns=columns)


def written_by_cosim(folder: Path) -> bool:
    """True if ``folder`` holds an embedded export and nothing else: its manifest lists every file."""
    manifest = folder / MARK
    try:
        listed = set(manifest.read_text(encoding="utf-8").split())
    except OSError:
        return False
    return {p.name for p in folder.iterdir()} <= listed | {MARK}


def write(export: Export, folder: Path) -> Path:
    """Write ``export`` into ``folder``: a new folder, an empty one, or an earlier export (replaced
    whole); anything else is refused, nothing of it touched. The files are written beside it first
    and moved in at once, so a failed export leaves what was there."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"-o {folder}: expected a folder to write the sources into; that is a file")
    if folder.is_dir() and any(folder.iterdir()) and not written_by_cosim(folder):
        raise ExportError(f"-o {folder}: the folder holds files cosim did not write; choose a new or empty folder")
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for name, text in export.files.items():
            (staging / name).write_text(text, encoding="utf-8")
        (staging / MARK).write_text("\n".join(sorted(export.files)) + "\n", encoding="utf-8")
        if folder.is_dir():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old.", dir=folder.parent))
            os.rename(folder, old / folder.name)
            os.rename(staging, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(staging, folder)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return folder


def export_embedded(spec, Ts: float, precision: str, folder: Path) -> Path:
    """The embedded export of ``spec`` written into ``folder``."""
    return write(generate(spec, Ts, precision), folder)
