"""Policy latency per action (batch 1, 84x84, CPU) for the paper's ResNet-18 policy: eager
float32 (the baseline) against faster variants whose outputs must match it within 1e-4, plus
training images/s (forward + backward + AdamW, batch 32, augmentation on).

Variants: channels-last memory + inference mode; TorchScript trace + freeze (folds batch
norm into the convolutions) + optimize_for_inference; torch.compile when a compiler is
available; ONNX Runtime through ``eil.policy.runtime.OnnxPolicyRunner`` (what ``eil eval``
and ``eil deploy`` use by default on CPU). The fastest correct variant is reported as
``infer_ms``.

    python benchmarks/policy.py [--backbone resnet18|conv] [--reps 50]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from eil.nets import augment
from eil.policy.model import PolicyConfig, PolicyNet


def latency_ms(fn, x, s, reps: int) -> float:
    for _ in range(5):
        fn(x, s)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(x, s)
        times.append(time.perf_counter() - t0)
    times.sort()
    return 1000 * times[len(times) // 2]  # median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--backbone", default="resnet18")
    parser.add_argument("--reps", type=int, default=50)
    parser.add_argument("--size", type=int, default=84)
    args = parser.parse_args()
    torch.manual_seed(0)
    cfg = PolicyConfig(backbone=args.backbone, image_size=args.size, use_state=True)
    model = PolicyNet(cfg).eval()
    x = torch.randint(0, 255, (1, args.size, args.size, 3), dtype=torch.uint8)
    s = torch.randn(1, 6)

    def eager(x, s):
        with torch.no_grad():
            return model(x, s)

    reference = eager(x, s)
    results = {"eager": latency_ms(eager, x, s, args.reps)}

    fast = PolicyNet(cfg).eval()
    fast.load_state_dict(model.state_dict())
    fast = fast.to(memory_format=torch.channels_last)

    def channels_last(x, s):
        with torch.inference_mode():
            return fast(x, s)

    variants = {"channels_last_inference": channels_last}
    with torch.no_grad():
        traced = torch.jit.freeze(torch.jit.trace(model, (x, s)))
        scripted = torch.jit.optimize_for_inference(torch.jit.trace(model, (x, s)).eval())

    def jit_frozen(x, s):
        with torch.inference_mode():
            return traced(x, s)

    def jit_optimized(x, s):
        with torch.inference_mode():
            return scripted(x, s)

    variants["jit_freeze"] = jit_frozen
    variants["jit_optimize_for_inference"] = jit_optimized
    try:
        compiled = torch.compile(fast)

        def compile_(x, s):
            with torch.inference_mode():
                return compiled(x, s)

        compile_(x, s)
        variants["torch_compile"] = compile_
    except Exception as err:  # no C++ compiler, unsupported platform
        print(f"torch.compile unavailable: {type(err).__name__}")

    from eil.policy.runtime import OnnxPolicyRunner, onnx_available

    if onnx_available():
        runner = OnnxPolicyRunner(model)
        xn, sn = x.numpy(), s.numpy()

        def onnx_runtime(x, s):
            return torch.from_numpy(runner(xn, sn))[None]

        variants["onnx_runtime"] = onnx_runtime
    else:
        print("onnxruntime not installed: ONNX variant skipped")

    errors = {}
    for name, fn in variants.items():
        out = fn(x, s)
        errors[name] = float((out - reference).abs().max())
        if errors[name] <= 1e-4:
            results[name] = latency_ms(fn, x, s, args.reps)
        print(json.dumps({"variant": name, "max_abs_diff": errors[name], "ms": results.get(name)}))
    best = min((k for k in results if k != "eager"), key=results.get)

    # training throughput
    train_model = PolicyNet(cfg).train()
    opt = torch.optim.AdamW(train_model.parameters(), lr=3e-4)
    gen = torch.Generator().manual_seed(0)
    batch = torch.randint(0, 255, (32, args.size, args.size, 3), dtype=torch.uint8)
    states, actions = torch.randn(32, 6), torch.rand(32, 3) * 2 - 1
    n, t0 = 0, None
    for i in range(8):
        if i == 2:
            t0 = time.perf_counter()
        loss = train_model.loss(train_model(augment(batch, gen), states), actions)
        opt.zero_grad()
        loss.backward()
        opt.step()
        n += 32 if i >= 2 else 0
    train_ips = n / (time.perf_counter() - t0)

    print(
        json.dumps(
            {
                "backbone": args.backbone,
                "image_size": args.size,
                "infer_ms": round(results[best], 2),
                "infer_variant": best,
                "baseline_infer_ms": round(results["eager"], 2),
                "speedup": round(results["eager"] / results[best], 2),
                "variants_ms": {k: round(v, 2) for k, v in results.items()},
                "max_abs_diff": errors,
                "train_images_per_s": round(train_ips, 1),
                "threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
