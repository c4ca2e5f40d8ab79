"""Forward + backward throughput of the actor-critic presets (actor and critic together), on random inputs.

    python -m benchmarks.networks --device cpu --image-size 64 --batch-size 256 [--channels-last]

One JSON line per preset, then a markdown table (samples/s, ms per batch, parameters).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from benchmarks.common import report
from monopick.rl.config import ModelConfig
from monopick.rl.networks import PRESETS, ActorCritic

STATE_DIM = 23


def measure(cfg: ModelConfig, image_size: int, batch_size: int, steps: int, device: torch.device) -> dict:
    """Median samples/s of forward + backward of one batch over ``steps`` timed calls (after 2 untimed ones)."""
    model = ActorCritic(cfg, 7, image_size=image_size, state_dim=STATE_DIM).to(device)
    generator = torch.Generator(device="cpu").manual_seed(0)
    obs = {
        "rgb": torch.randint(0, 256, (batch_size, 3 * cfg.frame_stack, image_size, image_size), generator=generator,
                             dtype=torch.uint8),
        "cpe": torch.randn(batch_size, 3, generator=generator),
        "state": torch.randn(batch_size, STATE_DIM, generator=generator),
    }  # fmt: skip
    obs = {k: v.to(device) for k, v in obs.items()}

    def step() -> None:
        mu, value = model(model.normalize_obs(obs))
        model.zero_grad(set_to_none=True)
        (mu.square().mean() + value.square().mean()).backward()
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    times = []
    for i in range(steps + 2):
        begin = time.perf_counter()
        step()
        if i >= 2:
            times.append(time.perf_counter() - begin)
    seconds = statistics.median(times)
    return {
        "network": cfg.network if cfg.obs_mode == "pixels" else "state",
        "channels_last": cfg.channels_last,
        "params": sum(p.numel() for p in model.parameters()),
        "ms_per_batch": round(seconds * 1e3, 2),
        "samples_per_s": batch_size / seconds,
    }


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--channels-last", action="store_true", help="also time channels_last")
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    configs = [ModelConfig(network=n) for n in PRESETS]  # type: ignore[arg-type]
    if args.channels_last:
        configs += [ModelConfig(network=n, channels_last=True) for n in ("paper", "fast")]
    configs.append(ModelConfig(obs_mode="state"))
    rows = [measure(cfg, args.image_size, args.batch_size, args.steps, device) for cfg in configs]
    report(rows, ("network", "channels_last", "params", "ms_per_batch", "samples_per_s"))
    return rows


if __name__ == "__main__":
    main()
