"""Floor classification from the TCS230 colour sensor.

Pre-processing (median filter, down-sampling; :mod:`.preprocess`), training an
RBF SVM and exporting it to ONNX, running it with onnxruntime, and generating the
firmware's C header from the ONNX graph (:mod:`.cexport`).
"""

from pathlib import Path

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "data" / "floor6.onnx"
"""The built-in six-floor model: ``models/floor6.onnx`` (docs/classifier.md), shipped with
the package (``floorcal/data/floor6.onnx`` is a link to it in the source tree)."""
