"""Time of the learner-side image augmentation (``monopick.rl.augment``) on one DAgger / PPO minibatch, at a preset's
strengths; with ``--baseline FILE`` (another version's ``augment.py``, e.g. ``git show REV:monopick/rl/augment.py``),
both versions timed in turn in the same process, so the ratio holds on a noisy machine.

    python -m benchmarks.augment --device cpu --batch-size 448 --channels 6 [--baseline /tmp/augment_REV.py]

One JSON line per version (median ms per minibatch, images/s), then a markdown table.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from collections.abc import Callable

import torch

from benchmarks.common import report
from monopick.rl.augment import augment_images
from monopick.rl.config import TrainConfig
from monopick.training.presets import PRESETS


def load_augment(path: str) -> Callable:
    """``augment_images`` of the module file at ``path``."""
    spec = importlib.util.spec_from_file_location("augment_baseline", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"--baseline {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module.augment_images


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--preset", default="paper-pixels-robust-cpu", help="whose augment_* strengths to time")
    parser.add_argument("--batch-size", type=int, default=448, help="images per minibatch")
    parser.add_argument("--channels", type=int, default=6, help="3 x stacked frames")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--steps", type=int, default=10, help="timed minibatches per version")
    parser.add_argument("--baseline", default=None, help="another version's augment.py, timed beside this one")
    args = parser.parse_args(argv)
    if args.preset not in PRESETS:
        raise SystemExit(f"--preset {args.preset!r} is not one of {sorted(PRESETS)}")
    aug = TrainConfig.from_flat(PRESETS[args.preset]["ppo"]).update.augmentation
    if not aug.active:
        raise SystemExit(f"--preset {args.preset} augments nothing")
    device = torch.device(args.device)
    generator = torch.Generator(device=device).manual_seed(0)
    shape = (args.batch_size, args.channels, args.image_size, args.image_size)
    images = torch.randint(0, 256, shape, generator=generator, device=device, dtype=torch.uint8)
    versions = {"this checkout": augment_images}
    if args.baseline:
        versions[f"baseline ({args.baseline})"] = load_augment(args.baseline)  # reads the same fields of ``aug``
    times: dict[str, list[float]] = {name: [] for name in versions}
    for i in range(args.steps + 2):  # in turn, the first two rounds untimed
        for name, augment in versions.items():
            begin = time.perf_counter()
            augment(images, aug, generator)
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            if i >= 2:
                times[name].append(time.perf_counter() - begin)
    rows = []
    for name, seconds in times.items():
        median = statistics.median(seconds)
        rate = round(args.batch_size / median)
        rows.append({"version": name, "preset": args.preset, "batch": list(shape),
                     "ms_per_batch": round(median * 1e3, 1), "images_per_s": rate})  # fmt: skip
    report(rows, ["version", "ms_per_batch", "images_per_s"])
    return rows


if __name__ == "__main__":
    main()
