"""Fast CPU inference for a trained policy: the network exported to ONNX (in memory, nothing
written) and run by ONNX Runtime. ResNet-18 at 84 px takes about 4 ms per action here against
about 12-50 ms in eager torch (``benchmarks/policy.py``).

The exported graph is trusted only after it reproduces the torch network: at load time both
run on a few random inputs and must agree within ``atol``; otherwise the export is refused
and the caller falls back to torch. The control loop never sees which runtime it drives."""

from __future__ import annotations

import io
import warnings

import numpy as np
import torch

from eil import EilError

ATOL = 1e-4  # the same bound benchmarks/policy.py checks every variant against


def onnx_available() -> bool:
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


class OnnxPolicyRunner:
    """``(1, H, W, 3) uint8`` image (+ ``(1, 6)`` normalised state) -> ``(chunk * n_outputs,)``
    float32, the same numbers as ``PolicyNet.forward`` within ``atol``."""

    def __init__(self, model, threads: int | None = None, atol: float = ATOL, seed: int = 0):
        import onnxruntime as ort

        model = model.cpu().eval()
        self.use_state = bool(model.config.use_state)
        size = model.config.image_size
        gen = torch.Generator().manual_seed(seed)
        rgb = torch.randint(0, 256, (1, size, size, 3), dtype=torch.uint8, generator=gen)
        state = torch.randn(1, 6, generator=gen)
        args = (rgb, state) if self.use_state else (rgb,)
        names = ["image", "state"] if self.use_state else ["image"]
        buffer = io.BytesIO()
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(
                model,
                args,
                buffer,
                input_names=names,
                output_names=["out"],
                dynamo=False,
                opset_version=17,
            )
        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.intra_op_num_threads = threads or torch.get_num_threads()
        options.log_severity_level = 3
        self.session = ort.InferenceSession(
            buffer.getvalue(), options, providers=["CPUExecutionProvider"]
        )
        self.max_abs_diff = 0.0
        for _ in range(3):
            rgb = torch.randint(0, 256, rgb.shape, dtype=torch.uint8, generator=gen)
            state = torch.randn(1, 6, generator=gen)
            with torch.no_grad():
                expected = model(rgb, state if self.use_state else None)[0].numpy()
            got = self(rgb.numpy(), state.numpy())
            self.max_abs_diff = max(self.max_abs_diff, float(np.abs(got - expected).max()))
        if not self.max_abs_diff <= atol:
            raise EilError(
                f"the ONNX export of the policy differs from torch by {self.max_abs_diff:.2e} "
                f"(> {atol:g})"
            )

    def __call__(self, rgb: np.ndarray, state: np.ndarray) -> np.ndarray:
        feed = {"image": np.ascontiguousarray(rgb, dtype=np.uint8)}
        if self.use_state:
            feed["state"] = np.ascontiguousarray(state, dtype=np.float32)
        return self.session.run(None, feed)[0][0]
