"""Firmware export: a C header generated from the ONNX model, and a size check.

:func:`header_from_onnx` reads the ONNX graph that skl2onnx makes for
``Pipeline(StandardScaler(), SVC(kernel="rbf"))`` with ``zipmap=False`` -- an
``ai.onnx.ml`` Scaler feeding an ``ai.onnx.ml`` SVMClassifier -- and writes the
header ``firmware/lib/floorclass/svm.c`` classifies with (``models/<name>.h``).
It reads the ONNX attributes, never a scikit-learn object, so the firmware runs
exactly what onnxruntime runs. The float32 attribute values are printed as the
shortest decimal that reads back as the same float32, so nothing is rounded.

The model's ``metadata_props`` supply what the graph does not:

``floorcal.labels``
    JSON list of floor names; position ``k`` is class id ``k``. Required.
    With string class labels in the SVMClassifier every one must be in the list
    (its id is its position); with integer class labels each is an index into
    the list.
``floorcal.features``
    Feature definition, e.g. ``"rgb"`` or ``"rgb/clear"`` (default ``"rgb"``).
``floorcal.median_window``, ``floorcal.downsample_step``
    Pre-processing parameters (defaults 25 and 80).

:func:`check_fits_atmega328p` builds a firmware-like program (the model, the
classifier, four pre-processing channels) with avr-gcc for the ATmega328P and
refuses, with :class:`ModelTooLargeError`, a model whose flash or RAM does not
fit an Arduino UNO.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import onnx
from onnx import helper

from floorcal.classify.preprocess import (
    DEFAULT_STEP,
    DEFAULT_WINDOW,
    PreprocessError,
    check_parameters,
)
from floorcal.errors import FloorcalError, os_reason

# ---- metadata keys shared with the training/export side --------------------
META_LABELS: Final[str] = "floorcal.labels"
META_FEATURES: Final[str] = "floorcal.features"
META_MEDIAN_WINDOW: Final[str] = "floorcal.median_window"
META_DOWNSAMPLE_STEP: Final[str] = "floorcal.downsample_step"
DEFAULT_FEATURES: Final[str] = "rgb"

ML_DOMAIN: Final[str] = "ai.onnx.ml"

# ---- ATmega328P (Arduino UNO) budget ---------------------------------------
FLASH_BYTES: Final[int] = 32768
"""Flash of the ATmega328P."""
BOOTLOADER_BYTES: Final[int] = 512
"""Optiboot, the UNO's bootloader, occupies the top 512 bytes of flash."""
FLASH_LIMIT: Final[int] = FLASH_BYTES - BOOTLOADER_BYTES
RAM_BYTES: Final[int] = 2048
"""SRAM of the ATmega328P."""
STACK_RESERVE: Final[int] = 512
"""SRAM kept free of static data for the stack.

fc_svm_classify() needs 87 bytes of stack on AVR (``avr-gcc -Os -fstack-usage``:
its scaled-feature and vote buffers and saved registers) plus a few bytes for
expf and the float routines; fc_pre_push() needs 14. The rest covers the
callers' frames and interrupt handlers (an AVR ISR pushes up to ~35 bytes) of
a real sketch.
"""
AVR_MCU: Final[str] = "atmega328p"
SIZE_PROGRAM_CHANNELS: Final[int] = 4
"""The size-check program filters four channels (the TCS230's red, green, blue
and clear photodiode sets): the most any feature definition needs."""
AVR_MAX_OBJECT_BYTES: Final[int] = 32767
"""avr-gcc cannot define an object larger than its 16-bit ptrdiff_t allows."""

MAX_CLASS_ID: Final[int] = 255
"""Class ids are stored as uint8_t."""

FLOAT_BYTES: Final[int] = 4
U16_BYTES: Final[int] = 2

FIRMWARE_DIR: Final[Path] = Path(__file__).resolve().parents[3] / "firmware" / "lib" / "floorclass"
"""Where svm.c and preprocess.c live in the repository."""


class ExportError(FloorcalError):
    """An ONNX model the firmware export cannot use."""


class ModelTooLargeError(FloorcalError):
    """A model whose code and parameters do not fit the ATmega328P."""


class ToolchainMissingError(FloorcalError):
    """The AVR toolchain needed for the size check is not installed."""


# ---- reading the ONNX model -------------------------------------------------
@dataclass(frozen=True)
class SvmParams:
    """Everything the firmware needs, as read from the ONNX model."""

    labels: tuple[str, ...]
    """Class names in the SVMClassifier's class order (class index 0, 1, ...)."""
    class_ids: tuple[int, ...]
    """Class id of each class index (position in ``floorcal.labels``)."""
    vectors_per_class: tuple[int, ...]
    support_vectors: np.ndarray  # (n_vectors, n_features) float32
    coefficients: np.ndarray  # (n_classes - 1, n_vectors) float32
    rho: np.ndarray  # (n_pairs,) float32
    gamma: np.float32
    scaler_offset: np.ndarray  # (n_features,) float32
    scaler_scale: np.ndarray  # (n_features,) float32
    features: str
    median_window: int
    downsample_step: int
    sha256: str

    @property
    def n_classes(self) -> int:
        return len(self.labels)

    @property
    def n_features(self) -> int:
        return int(self.support_vectors.shape[1])

    @property
    def n_vectors(self) -> int:
        return int(self.support_vectors.shape[0])

    @property
    def n_pairs(self) -> int:
        return self.n_classes * (self.n_classes - 1) // 2

    @property
    def hash32(self) -> int:
        """First 32 bits of the SHA-256, big-endian."""
        return int(self.sha256[:8], 16)


def _load(onnx_path_or_model: str | Path | onnx.ModelProto) -> tuple[onnx.ModelProto, bytes, str]:
    if isinstance(onnx_path_or_model, onnx.ModelProto):
        model = onnx_path_or_model
        return model, model.SerializeToString(), "<in-memory model>"
    path = Path(onnx_path_or_model)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ExportError(f"{path}: cannot read ONNX model: {os_reason(exc)}") from None
    try:
        model = onnx.load_from_string(data)
    except Exception as exc:  # onnx raises DecodeError and others
        raise ExportError(f"{path}: not an ONNX model ({type(exc).__name__})") from exc
    return model, data, str(path)


def _attrs(node: onnx.NodeProto) -> dict[str, object]:
    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def _floats(values: object) -> np.ndarray:
    return np.asarray(list(values) if values is not None else [], dtype=np.float32)  # type: ignore[call-overload]


def _labels_from_metadata(meta: dict[str, str], where: str) -> list[str]:
    if META_LABELS not in meta:
        raise ExportError(
            f"{where}: metadata_props has no {META_LABELS!r} (JSON list of floor names); "
            "re-export the model with its labels"
        )
    try:
        labels = json.loads(meta[META_LABELS])
    except json.JSONDecodeError as exc:
        raise ExportError(f"{where}: {META_LABELS} is not valid JSON: {exc.msg}") from exc
    if (
        not isinstance(labels, list)
        or not labels
        or not all(isinstance(s, str) and s for s in labels)
    ):
        raise ExportError(f"{where}: {META_LABELS} must be a non-empty JSON list of names")
    if len(set(labels)) != len(labels):
        raise ExportError(f"{where}: {META_LABELS} lists a name twice")
    return labels


def _int_meta(meta: dict[str, str], key: str, default: int, where: str) -> int:
    if key not in meta:
        return default
    text = meta[key].strip()
    if not re.fullmatch(r"[0-9]+", text):
        raise ExportError(f"{where}: metadata {key} must be a positive integer, got {text!r}")
    return int(text)


def read_svm_params(onnx_path_or_model: str | Path | onnx.ModelProto) -> SvmParams:
    """Read the Scaler + SVMClassifier parameters and the floorcal metadata.

    Raises :class:`ExportError` (one line) if the graph is not one the firmware
    can reproduce: not an RBF SVMClassifier fed by the float input (directly or
    through a Scaler), or inconsistent attribute sizes, or missing labels.
    """
    model, data, where = _load(onnx_path_or_model)
    graph = model.graph
    svms = [n for n in graph.node if n.op_type == "SVMClassifier" and n.domain == ML_DOMAIN]
    if len(svms) != 1:
        raise ExportError(f"{where}: expected one ai.onnx.ml SVMClassifier node, found {len(svms)}")
    svm = svms[0]

    if len(graph.input) != 1:
        raise ExportError(f"{where}: expected one graph input, found {len(graph.input)}")
    graph_input = graph.input[0]
    elem_type = graph_input.type.tensor_type.elem_type
    if elem_type != onnx.TensorProto.FLOAT:
        raise ExportError(
            f"{where}: input {graph_input.name!r} is "
            f"{onnx.TensorProto.DataType.Name(elem_type)}; the firmware computes in float, "
            "export with a FloatTensorType input"
        )
    if not graph.output or graph.output[0].name != svm.output[0]:
        raise ExportError(
            f"{where}: the first graph output is not the SVMClassifier's label output"
        )

    producers = {out: n for n in graph.node for out in n.output}
    svm_in = svm.input[0]
    scaler_offset: np.ndarray | None
    scaler_scale: np.ndarray | None
    if svm_in == graph_input.name:
        scaler_offset = scaler_scale = None  # no scaling in the pipeline
    else:
        scaler = producers.get(svm_in)
        if scaler is None or scaler.op_type != "Scaler" or scaler.domain != ML_DOMAIN:
            kind = "nothing" if scaler is None else scaler.op_type
            raise ExportError(
                f"{where}: the SVMClassifier is fed by {kind}, expected an ai.onnx.ml Scaler "
                "on the graph input"
            )
        if scaler.input[0] != graph_input.name:
            raise ExportError(f"{where}: the Scaler does not read the graph input directly")
        sa = _attrs(scaler)
        scaler_offset = _floats(sa.get("offset"))
        scaler_scale = _floats(sa.get("scale"))

    a = _attrs(svm)
    kernel = a.get("kernel_type", b"LINEAR")
    kernel = kernel.decode() if isinstance(kernel, bytes) else str(kernel)
    if kernel != "RBF":
        raise ExportError(f"{where}: kernel_type is {kernel}; the firmware implements RBF only")
    kernel_params = _floats(a.get("kernel_params"))
    if kernel_params.size < 1:
        raise ExportError(f"{where}: SVMClassifier has no kernel_params (gamma)")
    gamma = np.float32(kernel_params[0])

    vpc = tuple(int(v) for v in a.get("vectors_per_class", []))  # type: ignore[attr-defined]
    if "classlabels_strings" in a:
        svm_labels: list[str | int] = [
            s.decode() if isinstance(s, bytes) else str(s)
            for s in a["classlabels_strings"]  # type: ignore[attr-defined]
        ]
    elif "classlabels_ints" in a:
        svm_labels = [int(v) for v in a["classlabels_ints"]]  # type: ignore[attr-defined]
    else:
        raise ExportError(f"{where}: SVMClassifier has no class labels")
    n_classes = len(svm_labels)
    if n_classes < 2:
        raise ExportError(f"{where}: the SVMClassifier has {n_classes} class; need at least 2")
    if len(vpc) != n_classes or sum(vpc) == 0 or min(vpc) < 0:
        raise ExportError(
            f"{where}: vectors_per_class {list(vpc)} does not match {n_classes} classes"
        )
    n_vectors = sum(vpc)
    sv = _floats(a.get("support_vectors"))
    if sv.size % n_vectors != 0 or sv.size == 0:
        raise ExportError(
            f"{where}: {sv.size} support-vector values do not divide into {n_vectors} vectors"
        )
    n_features = sv.size // n_vectors
    sv = sv.reshape(n_vectors, n_features)
    coef = _floats(a.get("coefficients"))
    if coef.size != (n_classes - 1) * n_vectors:
        raise ExportError(
            f"{where}: {coef.size} coefficients, expected (classes - 1) x vectors = "
            f"{(n_classes - 1) * n_vectors}"
        )
    coef = coef.reshape(n_classes - 1, n_vectors)
    n_pairs = n_classes * (n_classes - 1) // 2
    rho = _floats(a.get("rho"))
    if rho.size != n_pairs:
        raise ExportError(f"{where}: {rho.size} rho values, expected one per pair = {n_pairs}")

    if scaler_offset is None or scaler_scale is None:
        scaler_offset = np.zeros(n_features, dtype=np.float32)
        scaler_scale = np.ones(n_features, dtype=np.float32)
    if scaler_offset.size != scaler_scale.size or scaler_offset.size not in (1, n_features):
        raise ExportError(
            f"{where}: Scaler offset/scale sizes {scaler_offset.size}/{scaler_scale.size} "
            f"do not match {n_features} features"
        )
    # onnxruntime broadcasts a single offset/scale over all features.
    scaler_offset = np.broadcast_to(scaler_offset, (n_features,)).astype(np.float32)
    scaler_scale = np.broadcast_to(scaler_scale, (n_features,)).astype(np.float32)

    for name, arr in (
        ("support_vectors", sv),
        ("coefficients", coef),
        ("rho", rho),
        ("kernel_params", kernel_params[:1]),
        ("Scaler offset", scaler_offset),
        ("Scaler scale", scaler_scale),
    ):
        if not np.all(np.isfinite(arr)):
            raise ExportError(f"{where}: {name} contains a non-finite value")

    meta = {p.key: p.value for p in model.metadata_props}
    names = _labels_from_metadata(meta, where)
    labels: list[str] = []
    ids: list[int] = []
    for lab in svm_labels:
        if isinstance(lab, str):
            if lab not in names:
                raise ExportError(f"{where}: class label {lab!r} is not in {META_LABELS} {names}")
            ids.append(names.index(lab))
            labels.append(lab)
        else:
            if not 0 <= lab < len(names):
                raise ExportError(
                    f"{where}: integer class label {lab} is not an index into {META_LABELS} "
                    f"({len(names)} names)"
                )
            ids.append(lab)
            labels.append(names[lab])

    features = meta.get(META_FEATURES, DEFAULT_FEATURES).strip() or DEFAULT_FEATURES
    window = _int_meta(meta, META_MEDIAN_WINDOW, DEFAULT_WINDOW, where)
    step = _int_meta(meta, META_DOWNSAMPLE_STEP, DEFAULT_STEP, where)
    try:
        window, step = check_parameters(window, step)
    except PreprocessError as exc:
        raise ExportError(f"{where}: {exc}") from exc

    return SvmParams(
        labels=tuple(labels),
        class_ids=tuple(ids),
        vectors_per_class=vpc,
        support_vectors=sv,
        coefficients=coef,
        rho=rho,
        gamma=gamma,
        scaler_offset=scaler_offset,
        scaler_scale=scaler_scale,
        features=features,
        median_window=window,
        downsample_step=step,
        sha256=hashlib.sha256(data).hexdigest(),
    )


# ---- writing the header -----------------------------------------------------
def c_float(value: float | np.floating) -> str:
    """A C float literal that reads back as exactly the same float32."""
    v = np.float32(value)
    if not np.isfinite(v):
        raise ExportError(f"cannot write non-finite float {v} to a C header")
    return np.format_float_scientific(v, unique=True) + "f"


def c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8; anything but printable ASCII as octal)."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in '\\"':
            out.append("\\" + ch)
        elif 0x20 <= byte < 0x7F and ch != "?":  # '?' escaped: no trigraphs
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def c_identifier(name: str) -> str:
    """``name`` made a valid lower-case C identifier (a model name or label)."""
    ident = re.sub(r"[^0-9A-Za-z_]", "_", name).strip("_").lower()
    ident = re.sub(r"_+", "_", ident)
    if not ident:
        raise ExportError(f"model name {name!r} has no character usable in a C identifier")
    if ident[0].isdigit():
        ident = "m_" + ident
    return ident


def _float_rows(arr: np.ndarray, per_line: int, indent: str = "    ") -> str:
    flat = [c_float(v) for v in np.asarray(arr, dtype=np.float32).ravel()]
    lines = [
        indent + ", ".join(flat[i : i + per_line]) + "," for i in range(0, len(flat), per_line)
    ]
    return "\n".join(lines)


def render_header(params: SvmParams, name: str) -> str:
    """The C header text for ``params`` (see :func:`header_from_onnx`)."""
    ident = c_identifier(name)
    guard = f"FLOORCLASS_MODEL_{ident.upper()}_H"
    p = f"fc_model_{ident}"
    nc, nf, nv, npairs = params.n_classes, params.n_features, params.n_vectors, params.n_pairs

    class_macros: list[str] = []
    used: set[str] = set()
    for index, label in enumerate(params.labels):
        macro = "FC_MODEL_CLASS_" + c_identifier(label).upper()
        if macro in used:
            macro = f"{macro}_{index}"
        used.add(macro)
        class_macros.append(f"#define {macro} {index}u /* {c_string(label)} */")

    label_strings = "\n".join(
        f"static const char {p}_label_{i}[] FC_PROGMEM = {c_string(lab)};"
        for i, lab in enumerate(params.labels)
    )
    label_table = "\n".join(f"    {p}_label_{i}," for i in range(nc))
    ids = ", ".join(str(i) for i in params.class_ids)
    vpc = ", ".join(f"{v}u" for v in params.vectors_per_class)
    max_label = max(len(lab.encode("utf-8")) for lab in params.labels)
    if max(params.class_ids) > MAX_CLASS_ID:
        raise ExportError(f"class ids above {MAX_CLASS_ID} do not fit the header's uint8_t table")

    return f"""\
/*
 * Floor classifier model {name!r}, generated by floorcal.classify.cexport from
 * the ONNX model with SHA-256 {params.sha256}.
 * Do not edit: regenerate it from the ONNX file.
 *
 * {nc} classes, {nf} features ({params.features}), {nv} support vectors, RBF kernel.
 * Pre-processing: median window {params.median_window}, down-sampling step \
{params.downsample_step}.
 * Flash for the parameters: {model_flash_bytes(nc, nf, nv)} bytes (FC_PROGMEM).
 */
#ifndef {guard}
#define {guard}

#include <stdint.h>

#include "svm.h"

#define FC_MODEL_NAME {c_string(name)}
#define FC_MODEL_SHA256 "{params.sha256}"
#define FC_MODEL_HASH32 0x{params.hash32:08X}UL /* first 32 bits of FC_MODEL_SHA256 */

/* Pre-processing the model was trained with (pass to fc_pre_init()). */
#define FC_MODEL_MEDIAN_WINDOW {params.median_window}u
#define FC_MODEL_DOWNSAMPLE_STEP {params.downsample_step}u
#if defined(FLOORCLASS_MAX_WINDOW) && (FC_MODEL_MEDIAN_WINDOW > FLOORCLASS_MAX_WINDOW)
#error "the model's median window exceeds FLOORCLASS_MAX_WINDOW"
#endif

/* Feature definition (floorcal.features metadata), in the model's input order. */
#define FC_MODEL_FEATURES {c_string(params.features)}

#define FC_MODEL_N_CLASSES {nc}u
#define FC_MODEL_N_FEATURES {nf}u
#define FC_MODEL_N_VECTORS {nv}u
#define FC_MODEL_N_PAIRS {npairs}u
#if (FC_MODEL_N_CLASSES > FC_SVM_MAX_CLASSES) || (FC_MODEL_N_FEATURES > FC_SVM_MAX_FEATURES)
#error "the model exceeds FC_SVM_MAX_CLASSES or FC_SVM_MAX_FEATURES"
#endif

/* Class indices returned by fc_svm_classify(). */
{chr(10).join(class_macros)}

/* Class names by class index (strings in FC_PROGMEM; read with fc_read_ptr). */
#define FC_MODEL_LABEL_MAX_LEN {max_label}u /* bytes, without the terminating NUL */
{label_strings}
static const char *const {p}_labels[FC_MODEL_N_CLASSES] FC_PROGMEM = {{
{label_table}
}};

/* Class id of each class index: its position in the model's floorcal.labels. */
static const uint8_t {p}_class_ids[FC_MODEL_N_CLASSES] FC_PROGMEM = {{{ids}}};

static const uint16_t {p}_vectors_per_class[FC_MODEL_N_CLASSES] FC_PROGMEM = {{{vpc}}};

/* Scaler: z = (x - offset) * scale. */
static const float {p}_scaler_offset[FC_MODEL_N_FEATURES] FC_PROGMEM = {{
{_float_rows(params.scaler_offset, 4)}
}};
static const float {p}_scaler_scale[FC_MODEL_N_FEATURES] FC_PROGMEM = {{
{_float_rows(params.scaler_scale, 4)}
}};

/* Support vectors, grouped by class in class-index order, one per line. */
static const float {p}_support_vectors[FC_MODEL_N_VECTORS * FC_MODEL_N_FEATURES] FC_PROGMEM = {{
{_float_rows(params.support_vectors, nf)}
}};

/* Dual coefficients, (n_classes - 1) rows of n_vectors (LIBSVM layout). */
static const float {p}_coefficients[(FC_MODEL_N_CLASSES - 1u) * FC_MODEL_N_VECTORS] FC_PROGMEM = {{
{_float_rows(params.coefficients, 6)}
}};

/* One rho per class pair, in the order (0,1), (0,2), ..., (1,2), ... */
static const float {p}_rho[FC_MODEL_N_PAIRS] FC_PROGMEM = {{
{_float_rows(params.rho, 6)}
}};

static const fc_svm_model_t {p} = {{
    FC_MODEL_N_CLASSES,
    FC_MODEL_N_FEATURES,
    FC_MODEL_N_VECTORS,
    {c_float(params.gamma)}, /* gamma */
    {p}_vectors_per_class,
    {p}_support_vectors,
    {p}_coefficients,
    {p}_rho,
    {p}_scaler_offset,
    {p}_scaler_scale,
}};

#define FC_MODEL (&{p})
#define FC_MODEL_LABELS {p}_labels
#define FC_MODEL_CLASS_IDS {p}_class_ids

#endif /* {guard} */
"""


def header_from_onnx(onnx_path_or_model: str | Path | onnx.ModelProto, name: str) -> str:
    """C header text (``models/<name>.h``) for the ONNX model's Scaler + SVMClassifier.

    The model hash is the SHA-256 of the ONNX file's bytes (of the serialised
    model when given a ``ModelProto``).
    """
    return render_header(read_svm_params(onnx_path_or_model), name)


# ---- ATmega328P size check --------------------------------------------------
@dataclass(frozen=True)
class ModelSizes:
    """Dimensions of a model, enough to estimate and check its size."""

    n_classes: int
    n_features: int
    n_vectors: int

    @property
    def flash_bytes(self) -> int:
        return model_flash_bytes(self.n_classes, self.n_features, self.n_vectors)


def model_flash_bytes(n_classes: int, n_features: int, n_vectors: int) -> int:
    """Bytes of FC_PROGMEM parameter arrays (labels excluded)."""
    n_pairs = n_classes * (n_classes - 1) // 2
    floats = n_vectors * n_features + (n_classes - 1) * n_vectors + n_pairs + 2 * n_features
    return floats * FLOAT_BYTES + n_classes * U16_BYTES + n_classes


@dataclass(frozen=True)
class SizeReport:
    """Sizes of the firmware-like program built for the ATmega328P (bytes)."""

    flash: int
    """Program flash: .text + .data initialisers (code, PROGMEM model, constants)."""
    ram: int
    """Static RAM: .data + .bss (four filter channels, the pair accumulators, ...)."""
    model_flash: int
    """Of ``flash``, the model's parameter arrays."""
    kernel_buffer: int
    """Of ``ram``, the per-pair accumulators fc_svm_classify() works in."""
    flash_limit: int = FLASH_LIMIT
    ram_limit: int = RAM_BYTES - STACK_RESERVE
    stack_reserve: int = STACK_RESERVE

    @property
    def fits(self) -> bool:
        return self.flash <= self.flash_limit and self.ram <= self.ram_limit

    def summary(self) -> str:
        return (
            f"flash {self.flash} B of {self.flash_limit} B (model {self.model_flash} B), "
            f"RAM {self.ram} B of {self.ram_limit} B "
            f"({RAM_BYTES} B less a {self.stack_reserve} B stack reserve)"
        )


_SIZE_MAIN: Final[str] = """\
/* Firmware-like program for the size check: four filtered channels feeding the
 * classifier, with volatile I/O so nothing is optimised away. */
#include <stdint.h>

#include "preprocess.h"
#include "svm.h"
#include "model.h"

#define N_CHANNELS {channels}u

static fc_pre_t channels[N_CHANNELS];
static fc_svm_acc_t pair_sums[FC_MODEL_N_PAIRS];
volatile uint32_t sample_in;
volatile uint8_t class_out;
volatile uint8_t id_out;

int main(void)
{{
    float x[FC_MODEL_N_FEATURES];
    uint8_t ch;

    for (ch = 0u; ch < N_CHANNELS; ++ch) {{
        (void)fc_pre_init(&channels[ch], FC_MODEL_MEDIAN_WINDOW, FC_MODEL_DOWNSAMPLE_STEP);
    }}
    for (ch = 0u; ch < FC_MODEL_N_FEATURES; ++ch) {{
        x[ch] = 0.0f;
    }}
    for (;;) {{
        uint32_t value[N_CHANNELS];
        uint8_t ready = 0u;
        uint8_t c;

        for (ch = 0u; ch < N_CHANNELS; ++ch) {{
            if (fc_pre_push(&channels[ch], sample_in, &value[ch])) {{
                ++ready;
            }}
        }}
        if (ready == N_CHANNELS) {{
            /* A brightness-normalised feature costs a float division. */
            for (ch = 0u; ch < FC_MODEL_N_FEATURES; ++ch) {{
                x[ch] = (float)value[ch % N_CHANNELS] / ((float)value[N_CHANNELS - 1u] + 1.0f);
            }}
            c = fc_svm_classify(FC_MODEL, x, pair_sums);
            class_out = c;
            id_out = fc_read_u8(&FC_MODEL_CLASS_IDS[c < FC_MODEL_N_CLASSES ? c : 0u]);
        }}
    }}
}}
"""


def _dummy_params(sizes: ModelSizes) -> SvmParams:
    rng = np.random.default_rng(0)
    nc, nf, nv = sizes.n_classes, sizes.n_features, sizes.n_vectors
    vpc = [nv // nc + (1 if i < nv % nc else 0) for i in range(nc)]
    return SvmParams(
        labels=tuple(f"class {i}" for i in range(nc)),
        class_ids=tuple(range(nc)),
        vectors_per_class=tuple(vpc),
        support_vectors=rng.normal(size=(nv, nf)).astype(np.float32),
        coefficients=rng.normal(size=(nc - 1, nv)).astype(np.float32),
        rho=rng.normal(size=nc * (nc - 1) // 2).astype(np.float32),
        gamma=np.float32(0.5),
        scaler_offset=np.zeros(nf, dtype=np.float32),
        scaler_scale=np.ones(nf, dtype=np.float32),
        features=DEFAULT_FEATURES,
        median_window=DEFAULT_WINDOW,
        downsample_step=DEFAULT_STEP,
        sha256="0" * 64,
    )


_HEADER_DIMS = {
    "n_classes": re.compile(r"#define FC_MODEL_N_CLASSES (\d+)u"),
    "n_features": re.compile(r"#define FC_MODEL_N_FEATURES (\d+)u"),
    "n_vectors": re.compile(r"#define FC_MODEL_N_VECTORS (\d+)u"),
}


def _sizes_of_header(header: str) -> ModelSizes:
    dims: dict[str, int] = {}
    for key, pattern in _HEADER_DIMS.items():
        match = pattern.search(header)
        if match is None:
            raise ExportError(f"not a floorclass model header: no {pattern.pattern.split()[1]}")
        dims[key] = int(match.group(1))
    return ModelSizes(**dims)


def _too_large(report_flash: int, report_ram: int, sizes: ModelSizes, ram_limit: int) -> str:
    return (
        f"model does not fit the ATmega328P: flash {report_flash} B (limit {FLASH_LIMIT} B; "
        f"model parameters {sizes.flash_bytes} B for {sizes.n_vectors} support vectors x "
        f"{sizes.n_features} features, {sizes.n_classes} classes), RAM {report_ram} B "
        f"(limit {ram_limit} B); options: fewer support vectors (a larger C, a smaller or "
        "cleaner training set), fewer features, fewer classes"
    )


def _require(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        raise ToolchainMissingError(
            f"{tool} not found: the ATmega328P size check needs the AVR toolchain "
            "(apt-get install gcc-avr avr-libc binutils-avr)"
        )
    return path


def _avr_sections(avr_size: str, elf: Path) -> dict[str, int]:
    out = subprocess.run(
        [avr_size, "-A", str(elf)], check=True, capture_output=True, text=True
    ).stdout
    sections: dict[str, int] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    return sections


def check_fits_atmega328p(
    header_or_sizes: str | ModelSizes,
    *,
    stack_reserve: int = STACK_RESERVE,
    firmware_dir: Path = FIRMWARE_DIR,
) -> SizeReport:
    """Build the model into a firmware-like ATmega328P program and check its size.

    ``header_or_sizes`` is a generated header's text, or :class:`ModelSizes`
    (a header with those dimensions and dummy values is generated). The program
    (svm.c, preprocess.c, the model, four filter channels, a main loop) is
    compiled with ``avr-gcc -mmcu=atmega328p -Os``; flash (.text + .data) must
    not exceed 32 KB less the 512-byte bootloader, and static RAM (.data + .bss,
    which includes the classifier's accumulators) 2048 B less ``stack_reserve``.

    Returns the :class:`SizeReport`; raises :class:`ModelTooLargeError` (one
    line with the sizes and what to change) if it does not fit, and
    :class:`ToolchainMissingError` if avr-gcc or avr-size is missing.
    """
    ram_limit = RAM_BYTES - stack_reserve
    if isinstance(header_or_sizes, ModelSizes):
        sizes = header_or_sizes
        if sizes.n_classes < 2 or sizes.n_features < 1 or sizes.n_vectors < sizes.n_classes:
            raise ExportError(f"unusable model dimensions {sizes}")
        header = None
    else:
        header = header_or_sizes
        sizes = _sizes_of_header(header)

    # Refuse without compiling what avr-gcc could not even build: an array over
    # its object-size limit, or parameters alone larger than the flash.
    largest = (
        max(sizes.n_vectors * sizes.n_features, (sizes.n_classes - 1) * sizes.n_vectors)
        * FLOAT_BYTES
    )
    if largest > AVR_MAX_OBJECT_BYTES or sizes.flash_bytes > FLASH_LIMIT:
        raise ModelTooLargeError(_too_large(sizes.flash_bytes, 0, sizes, ram_limit))

    if header is None:
        header = render_header(_dummy_params(sizes), "size_check")

    avr_gcc = _require("avr-gcc")
    avr_size = _require("avr-size")
    with tempfile.TemporaryDirectory(prefix="floorclass-avr-") as tmp:
        work = Path(tmp)
        (work / "model.h").write_text(header, encoding="utf-8")
        (work / "main.c").write_text(
            _SIZE_MAIN.format(channels=SIZE_PROGRAM_CHANNELS), encoding="utf-8"
        )
        elf = work / "size_check.elf"
        cmd = [
            avr_gcc,
            f"-mmcu={AVR_MCU}",
            "-Os",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-ffunction-sections",
            "-fdata-sections",
            "-Wl,--gc-sections",
            f"-I{firmware_dir}",
            f"-I{work}",
            str(work / "main.c"),
            str(firmware_dir / "svm.c"),
            str(firmware_dir / "preprocess.c"),
            "-o",
            str(elf),
            "-lm",  # avr-libc's float routines: smaller than libgcc's
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            overflow = re.search(r"region [`']text' overflowed by (\d+) bytes", proc.stderr)
            if overflow:
                flash = FLASH_BYTES + int(overflow.group(1))
                raise ModelTooLargeError(_too_large(flash, 0, sizes, ram_limit))
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr)
            raise ExportError(f"avr-gcc could not build the size-check program: {first.strip()}")
        sections = _avr_sections(avr_size, elf)

    data = sections.get(".data", 0)
    report = SizeReport(
        flash=sections.get(".text", 0) + data,
        ram=data + sections.get(".bss", 0) + sections.get(".noinit", 0),
        model_flash=sizes.flash_bytes,
        kernel_buffer=(sizes.n_classes * (sizes.n_classes - 1) // 2) * FLOAT_BYTES,
        ram_limit=ram_limit,
        stack_reserve=stack_reserve,
    )
    if not report.fits:
        raise ModelTooLargeError(_too_large(report.flash, report.ram, sizes, ram_limit))
    return report


def sizes_of(params: SvmParams) -> ModelSizes:
    """The :class:`ModelSizes` of read parameters."""
    return ModelSizes(params.n_classes, params.n_features, params.n_vectors)


__all__: Sequence[str] = (
    "META_DOWNSAMPLE_STEP",
    "META_FEATURES",
    "META_LABELS",
    "META_MEDIAN_WINDOW",
    "ExportError",
    "ModelSizes",
    "ModelTooLargeError",
    "SizeReport",
    "SvmParams",
    "ToolchainMissingError",
    "check_fits_atmega328p",
    "header_from_onnx",
    "read_svm_params",
    "render_header",
)
