"""Batch-1 inference runtimes for the perception networks: OpenVINO, onnxruntime, torch.

``compile(model, examples)`` returns a callable that takes a frame as the camera gives it —
H×W×3 uint8 BGR at the network's input size — plus any further float inputs (the two-stream
model's optical flow, 1×C×H×W), and returns the network's output as a numpy array.

Measured on the 2-core development machine (Xeon with AMX, 1 thread, NSIDOR-Net,
preprocessing included; ``groundstation bench perception``): OpenVINO ~1.05 ms — its
preprocessing (u8 → float, BGR → RGB, /255, NHWC → NCHW) is compiled into the graph, and on
CPUs with native bf16 (AMX, AVX-512 BF16) it runs the convolutions in bf16, its default
there; onnxruntime ~1.8 ms; torch eager channels-last ~3.9 ms. On a CPU without native bf16
(an AMD EPYC with AVX2, 2026-12-18) OpenVINO runs f32 and onnxruntime is the faster:
NSIDORA 537 against 436 frames/s, the heading network 2,428 against 1,260 crops/s, the person
detector 205 against 140 frames/s. So "auto" takes OpenVINO first where it reports BF16, else
onnxruntime first, then whichever is installed. ORT's int8 quantization measured slower on
the Xeon (2.0 ms), so none.
"""
from __future__ import annotations

import functools
import io
import threading
import warnings
from typing import Callable

import cv2
import numpy as np
import torch

BACKENDS = ("auto", "openvino", "onnx", "torch")
# One OpenVINO call at a time in the process: two models inferring on two threads (NSIDORA on
# the obstacle thread, the person detector on the people thread) deadlocked a follow dry run
# here (both threads inside ``infer``'s input copy, the GIL held) — seen once in a few runs
# with OpenVINO 2025 on this machine. The calls take 1–2 ms; serialised they still fit.
_OPENVINO_LOCK = threading.Lock()


def _bgr_to_nchw(frame: np.ndarray) -> np.ndarray:
    return cv2.dnn.blobFromImage(frame, 1 / 255.0, swapRB=True)


def _onnx_bytes(model: torch.nn.Module, examples: tuple) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, examples, buf, dynamo=False,
                          input_names=[f"x{i}" for i in range(len(examples))],
                          output_names=["y"])
    return buf.getvalue()


def _openvino(model, examples, threads):
    import openvino as ov
    from openvino.preprocess import ColorFormat, PrePostProcessor

    core = ov.Core()
    graph = core.read_model(_onnx_bytes(model, examples), b"")
    ppp = PrePostProcessor(graph)
    ppp.input(0).tensor().set_element_type(ov.Type.u8).set_layout(ov.Layout("NHWC")) \
        .set_color_format(ColorFormat.BGR)
    ppp.input(0).model().set_layout(ov.Layout("NCHW"))
    ppp.input(0).preprocess().convert_element_type(ov.Type.f32) \
        .convert_color(ColorFormat.RGB).scale(255.0)
    compiled = core.compile_model(ppp.build(), "CPU", {
        "INFERENCE_NUM_THREADS": threads, "NUM_STREAMS": 1, "PERFORMANCE_HINT": "LATENCY"})
    request = compiled.create_infer_request()
    precision = compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name()

    def run(frame, *rest):
        with _OPENVINO_LOCK:
            request.infer([frame[None], *rest])
            return request.get_output_tensor(0).data.copy()
    return run, f"openvino-{precision}"


def _onnxruntime(model, examples, threads):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL  # NCHWc layouts
    session = ort.InferenceSession(_onnx_bytes(model, examples), opts,
                                   providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]

    def run(frame, *rest):
        feeds = dict(zip(names, [_bgr_to_nchw(frame), *rest]))
        return session.run(None, feeds)[0]
    return run, "onnxruntime"


def _torch(model, examples, threads):
    model = model.eval().to(memory_format=torch.channels_last)

    def run(frame, *rest):
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)  # the render and capture threads need cores
        xs = [torch.from_numpy(a) for a in (_bgr_to_nchw(frame), *rest)]
        xs = [x.contiguous(memory_format=torch.channels_last) if x.dim() == 4 else x
              for x in xs]
        with torch.inference_mode():
            return model(*xs).numpy()
    return run, "torch"


_BUILDERS = {"openvino": _openvino, "onnx": _onnxruntime, "torch": _torch}


@functools.cache
def _auto_order() -> tuple[str, ...]:
    """The runtimes "auto" tries, fastest first on this CPU (see above)."""
    try:
        import openvino as ov
        native_bf16 = "BF16" in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    except Exception:  # not installed, or no CPU plugin: onnxruntime or torch anyway
        native_bf16 = False
    return ("openvino", "onnx", "torch") if native_bf16 else ("onnx", "openvino", "torch")


def compile(model: torch.nn.Module, examples: tuple, backend: str = "auto",
            threads: int = 1) -> tuple[Callable[..., np.ndarray], str]:
    """(run, name): ``run(frame_bgr_u8, *float_inputs)`` → output, and the runtime's name.
    ``examples``: float NCHW tensors of the network's inputs (for export)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}")
    model = model.eval()
    order = _auto_order() if backend == "auto" else (backend,)
    for name in order:
        try:
            return _BUILDERS[name](model, examples, threads)
        except ImportError:
            if backend != "auto":
                raise
    raise AssertionError("torch is always there")
