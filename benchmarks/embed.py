"""Embedding training throughput (frames/s through forward + TCC loss + backward + Adam) at
84x84 for the light conv backbone and ResNet-18, same batch (4 videos x 20 frames).

    python benchmarks/embed.py [--steps 10] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from eil.embed.encoders import Embedder, EncoderConfig
from eil.embed.tcc import tcc_loss


def frames_per_second(backbone: str, steps: int, device: str, videos=4, frames=20) -> float:
    torch.manual_seed(0)
    model = Embedder(EncoderConfig(backbone=backbone, image_size=84)).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    rgb = torch.randint(0, 255, (videos * frames, 84, 84, 3), dtype=torch.uint8, device=device)
    actions = torch.randn(videos * frames, 3, device=device)
    times = torch.linspace(0, 1, frames, device=device).repeat(videos, 1)

    def step():
        loss = tcc_loss(model(rgb, actions).view(videos, frames, -1), times)
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()  # warm-up
    if device == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    if device == "cuda":
        torch.cuda.synchronize()
    return steps * videos * frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    conv = frames_per_second("conv", args.steps, args.device)
    print(f"conv backbone:     {conv:8.1f} frames/s")
    resnet = frames_per_second("resnet18", max(2, args.steps // 3), args.device)
    print(f"resnet18 backbone: {resnet:8.1f} frames/s")
    print(
        json.dumps(
            {
                "conv_frames_per_s": round(conv, 1),
                "resnet18_frames_per_s": round(resnet, 1),
                "ratio": round(conv / resnet, 2),
                "device": args.device,
                "threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
