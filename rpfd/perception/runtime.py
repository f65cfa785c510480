"""OpenVINO as a second inference runtime for the ONNX models, behind ONNX Runtime's session API.

The detectors call ``session.get_inputs()`` / ``get_outputs()`` (``.name``, ``.type``,
``.shape``) and ``session.run(None, {name: array}) -> [arrays]``; :class:`OpenVinoSession`
gives the same over an OpenVINO compiled model, so a detector does not know which runtime
it has (``perception.runtime``).

Why a second runtime: on this project's x86 CPUs OpenVINO's CPU plug-in runs MoveNet-256
about 1.4x faster than ONNX Runtime at the same (f32) precision, with the same outputs, and
about 2.5x faster at ``bf16`` where the CPU has AMX / AVX512-BF16
(``rpfd bench perception --runtime ...``). A shorter inference also leaves less time for
the frame to be caught by a descheduled CPU, which is what the latency tail is made of.

OpenVINO compiles for static shapes: the model is compiled once per input shape it is
given (MoveNet: once per ``input_size``; a few hundred ms, at the first frame).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# ``import openvino`` loads its model-conversion tools, which send a usage event to Google
# Analytics when the openvino-telemetry package is importable (it is installed with openvino,
# and collecting is on by default). A robot daemon makes no network calls of its own accord:
# with the package blocked, OpenVINO falls back to its built-in no-op telemetry stub.
sys.modules.setdefault("openvino_telemetry", None)  # type: ignore[assignment]

# OpenVINO element type names -> ONNX Runtime's type strings (what the detectors check)
_OV_TYPES = {"i32": "tensor(int32)", "i64": "tensor(int64)", "f32": "tensor(float)", "f16": "tensor(float16)",
             "u8": "tensor(uint8)", "i8": "tensor(int8)", "boolean": "tensor(bool)"}


_CORE = None


def shared_core():
    """The process's one OpenVINO Core, never released.

    OpenVINO's CPU plug-in installs its own alternate signal stack on the calling thread when
    it first compiles a model, and each Core puts the previous one back when it is destroyed.
    With two Cores released out of order the main thread is left with a freed signal stack,
    and the next signal (SIGTERM: the daemon's stop) kills the process with SIGSEGV - seen in
    the test suite. One Core for the whole process sets it once, and it stays valid.
    """
    global _CORE
    if _CORE is None:
        import openvino as ov

        _CORE = ov.Core()
    return _CORE


@dataclass(frozen=True)
class TensorInfo:
    name: str
    type: str
    shape: list  # ints for static dims, None for dynamic ones


class OpenVinoSession:
    """An ONNX model on OpenVINO's CPU plug-in, with ONNX Runtime's ``run`` / ``get_inputs`` API.

    ``precision``: ``f32`` computes as the model is written (results equal ONNX Runtime's to
    float rounding); ``bf16`` lets the plug-in run in bfloat16 where the CPU has it natively
    (AMX / AVX512-BF16); elsewhere the session stays at f32 (``self.precision`` tells).
    """

    def __init__(self, path: str | Path, threads: int = 2, precision: str = "f32") -> None:
        self.path = Path(path)
        self._core = shared_core()
        # (on a broken file OpenVINO's other front ends print their own parse errors to stderr too)
        self._model = self._core.read_model(str(self.path))
        self.precision = precision
        if precision == "bf16" and "BF16" not in self._core.get_property("CPU", "OPTIMIZATION_CAPABILITIES"):
            self.precision = "f32"  # no bf16 on this CPU: OpenVINO would emulate it, slower than f32
        self._config = {
            "INFERENCE_PRECISION_HINT": self.precision,
            "INFERENCE_NUM_THREADS": int(threads),
            "PERFORMANCE_HINT": "LATENCY",
            "NUM_STREAMS": 1,
            # Pinning would tie the runtime's threads to cores that tracking, logging and the
            # control loop share with it; let the kernel place them.
            "ENABLE_CPU_PINNING": False,
        }
        self._inputs = [self._info(p) for p in self._model.inputs]
        self._outputs = [self._info(p) for p in self._model.outputs]
        self._compiled: dict[tuple, tuple[Any, Any]] = {}  # input shapes -> (compiled model, its infer request)

    @staticmethod
    def _info(port) -> TensorInfo:
        names = port.get_names()
        name = port.get_any_name() if names else ""
        et = port.get_element_type().get_type_name()
        shape = [d.get_length() if d.is_static else None for d in port.get_partial_shape()]
        return TensorInfo(name, _OV_TYPES.get(et, f"tensor({et})"), shape)

    def get_inputs(self) -> list[TensorInfo]:
        return list(self._inputs)

    def get_outputs(self) -> list[TensorInfo]:
        return list(self._outputs)

    def _request(self, arrays: list[np.ndarray]):
        key = tuple(a.shape for a in arrays)
        entry = self._compiled.get(key)
        if entry is None:
            model = self._model.clone()  # reshape() changes a model in place; the read one stays dynamic
            model.reshape({port: list(a.shape) for port, a in zip(model.inputs, arrays)})
            compiled = self._core.compile_model(model, "CPU", self._config)
            entry = (compiled, compiled.create_infer_request())  # the request never outlives its model
            self._compiled[key] = entry
        return entry[1]

    def run(self, output_names, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        """ONNX Runtime's ``run``: ``output_names`` None = all outputs; ``feed`` by input name."""
        arrays = [np.ascontiguousarray(feed[i.name]) for i in self._inputs]
        req = self._request(arrays)
        req.infer({k: a for k, a in enumerate(arrays)})
        wanted = range(len(self._outputs)) if output_names is None else \
            [next(k for k, o in enumerate(self._outputs) if o.name == n) for n in output_names]
        return [req.get_output_tensor(k).data.copy() for k in wanted]
