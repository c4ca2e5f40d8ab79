"""Named starting points for ``monopick train --preset NAME``: env settings, learner settings and an iteration
budget. Every learner setting is named by its flat :class:`monopick.rl.config.TrainConfig` field (the ``--ppo-*``
flag without its prefix); command-line flags override a preset's values."""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "cpu-smoke": {
        "doc": "a few iterations of the pixel policy on 4 CPU envs: checks the whole pipeline in about a minute",
        "env": {"num_envs": 4, "image_size": 32, "episode_length": 64, "device": "cpu"},
        "ppo": {"horizon": 8, "num_minibatches": 2, "mini_epochs": 2},
        "iterations": 3,
    },
    "cpu-state": {
        "doc": "the privileged MLP baseline on 8 CPU envs",
        "env": {"num_envs": 8, "renderer": "none", "device": "cpu"},
        "ppo": {"obs_mode": "state", "horizon": 16, "num_minibatches": 2},
        "iterations": 50,
    },
    "gpu": {
        "doc": "the pixel policy (paper's network) on 4096 GPU envs, 64x64",
        "env": {"num_envs": 4096, "image_size": 64},
        "ppo": {"obs_mode": "pixels", "network": "paper"},
        "iterations": 2000,
    },
    "gpu-fast": {
        "doc": "the pixel policy on 4096 GPU envs, 64x64, made cheap to update: fast network (strided convs, shared "
        "encoder), 2 mini-epochs (about 7x the training throughput of gpu: benchmarks/RESULTS.md)",
        "env": {"num_envs": 4096, "image_size": 64},
        "ppo": {"obs_mode": "pixels", "network": "fast", "horizon": 32, "mini_epochs": 2},
        "iterations": 2000,
    },
    "gpu-state": {
        "doc": "PPO on the privileged state (cube centres) on 4096 GPU envs, with the settings that made PPO grasp "
        "on 128 and 512 CPU envs: r_dis gain alpha 2, initial log-std -1, fixed lr 3e-4",
        "env": {"num_envs": 4096, "renderer": "none", "reward_alpha": 2.0},
        "ppo": {"obs_mode": "state", "init_log_std": -1.0, "lr_schedule": "fixed", "lr": 3e-4},
        "iterations": 1000,
    },
    "ppo-state": {
        "doc": "PPO from scratch on the privileged state, the task made learnable (issue #29): no camera, 20 Hz policy "
        "(physics at 120 Hz, 5 solver / 4 line-search iterations), 4 s episodes, moves of up to 0.5 m/s (faster "
        "random moves shake a held cube loose) and turns about the vertical alone, the staged reward with a settled "
        "stack, 30 % of episodes begin with the cube in the gripper and 20 % at the stack pose (the cube up to 12 mm "
        "above the grip site in both), a position gripper with a std floor of 0.3, friction 3 (grasps hold on both "
        "physics backends), gamma 0.97; 4096 GPU envs (on 2 CPU cores: ppo-state-cpu)",
        "env": {
            "num_envs": 4096,
            "renderer": "none",
            "policy_rate": 20.0,
            "episode_seconds": 4.0,
            "action_speed": (0.5, 0.5, 0.5, 0.0, 0.0, 3.0),
            "solver_iterations": 5,
            "solver_ls_iterations": 4,
            "reward": "staged",
            "success_settle_steps": 3,
            "grasped_starts": 0.3,
            "stack_starts": 0.2,
            "start_hand_offset": 0.012,
            "gripper": "position",
            "scene": {"friction": 3.0},
        },
        "ppo": {
            "obs_mode": "state",
            "init_log_std": -1.0,
            "gripper_std_floor": 0.3,
            "lr_schedule": "fixed",
            "lr": 3e-4,
            "gamma": 0.97,
        },
        "iterations": 3000,
    },
    "ppo-state-paper": {
        "doc": "the reference for ppo-state: the same PPO on the paper's task (Algorithm 3 reward, 60 Hz, 300-step "
        "episodes, no grasped starts) with issue #23's settings (alpha 0.5, success bonus, 3 cm steps), a stack "
        "settled for 3 steps (the bonus needs one), no camera",
        "env": {
            "num_envs": 4096,
            "renderer": "none",
            "reward_alpha": 0.5,
            "success_bonus": True,
            "success_settle_steps": 3,
            "action_scale": (0.03, 0.03, 0.03, 0.15, 0.15, 0.15),
        },
        "ppo": {"obs_mode": "state", "init_log_std": -1.0, "lr_schedule": "fixed", "lr": 3e-4},
        "iterations": 3000,
    },
    "ppo-pixels": {
        "doc": "PPO on the eye-in-hand image and CPE (the paper's method) on 2048 GPU envs, 64x64, fast network, "
        "asymmetric critic, with the env settings of ppo-state",
        "env": {
            "num_envs": 2048,
            "image_size": 64,
            "reward_alpha": 0.5,
            "success_bonus": True,
            "success_settle_steps": 3,
            "action_scale": (0.03, 0.03, 0.03, 0.15, 0.15, 0.15),
        },
        "ppo": {
            "obs_mode": "pixels",
            "network": "fast",
            "asymmetric_critic": True,
            "init_log_std": -1.0,
            "horizon": 32,
            "mini_epochs": 2,
            "lr_schedule": "fixed",
            "lr": 3e-4,
        },
        "iterations": 3000,
    },
    "paper-pixels": {
        "doc": "the paper's eye-in-hand policy (RGB + CPE), distilled from the scripted expert by DAgger on 2048 GPU "
        "envs, 64x64, 2 stacked frames, fast network; a quarter of the envs stays with the expert, an eighth is held "
        "out",
        "env": {"num_envs": 2048, "image_size": 64},
        "ppo": {
            "obs_mode": "pixels",
            "network": "fast",
            "frame_stack": 2,
            "asymmetric_critic": True,
            "teacher": "expert",
            "teacher_iterations": 10,
            "teacher_buffer": 131072,
            "teacher_floor": 0.25,
            "teacher_holdout": 0.125,
            "horizon": 16,
            "num_minibatches": 8,
            "mini_epochs": 2,
            "lr": 5e-4,
            "lr_schedule": "fixed",
        },
        "iterations": 2000,
    },
    "paper-state": {
        "doc": "the privileged MLP baseline (cube centres), distilled from the scripted expert by DAgger on 1024 "
        "envs; a quarter of them stays with the expert",
        "env": {"num_envs": 1024, "renderer": "none"},
        "ppo": {
            "obs_mode": "state",
            "teacher": "expert",
            "teacher_iterations": 10,
            "teacher_buffer": 131072,
            "teacher_floor": 0.25,
            "horizon": 16,
            "num_minibatches": 4,
            "mini_epochs": 4,
            "lr": 1e-3,
            "lr_schedule": "fixed",
        },
        "iterations": 2000,
    },
}
PRESETS["ppo-state-cpu"] = {
    "doc": "ppo-state on the CPU: 512 envs per process on MuJoCo's C library (physics_backend='mujoco-c', about 8x "
    "MuJoCo-Warp's CPU step) with 20 / 10 solver iterations (at 5 / 4 MuJoCo C blows up 0.2 % of random-action "
    "steps; it stops early when converged, so they cost 10 %); with --gpus 2, one process per core",
    "env": {
        **PRESETS["ppo-state"]["env"],
        "num_envs": 512,
        "device": "cpu",
        "physics_backend": "mujoco-c",
        "solver_iterations": 20,
        "solver_ls_iterations": 10,
    },
    "ppo": dict(PRESETS["ppo-state"]["ppo"]),
    "iterations": 3000,
}
PRESETS["paper-pixels-robust"] = {
    "doc": "paper-pixels made robust to what it never saw (issue #31): DAgger from the shipped policy (pass "
    "--init-policy monopick/pretrained/paper-pixels.pt) under the training appearance (light, tints, noise, zoom, "
    "mount), with photometric augmentation (brightness, contrast, colour, noise) and shifts, rotations and zooms of "
    "half of each minibatch's images (the expert's labels read the state); the geometric augmentation and the "
    "appearance widen from none as the held-out student keeps stacking (teacher_widen_at: at full strength from "
    "the start they tore the pretrained student down, benchmarks/RESULTS.md); the first episode only collects, so "
    "the loss weights are those of whole episodes, and an action the expert holds still weighs like one it uses; "
    "then the student drives, a quarter of the envs stays with the expert and the dataset keeps earlier data, at a "
    "fifth of paper-pixels' lr; 2048 GPU envs (on 2 CPU cores: paper-pixels-robust-cpu)",
    "env": {**PRESETS["paper-pixels"]["env"], "appearance": "train"},
    "ppo": {
        **PRESETS["paper-pixels"]["ppo"],
        "teacher_iterations": 1,
        "teacher_warmup": 19,
        "teacher_variance_eps": 3e-3,
        "teacher_widen_at": 0.85,
        "teacher_widen_step": 0.005,
        "lr": 1e-4,
        "augment_shift": 3.0,
        "augment_rotate_deg": 4.0,
        "augment_zoom": 0.15,
        "augment_brightness": 0.45,
        "augment_contrast": 0.3,
        "augment_color": 0.35,
        "augment_noise": 10.0,
        "augment_share": 0.5,
    },
    "iterations": 600,
}
_PHOTOMETRIC_DECAYING: dict[str, Any] = {
    "augment_shift": 0.0,
    "augment_rotate_deg": 0.0,
    "augment_zoom": 0.0,
    "teacher_widen_at": 0.0,
    "teacher_lr_decay": 450,
    "teacher_lr_final": 0.1,
}
"""What paper-pixels-robust-cpu and paper-pixels-camera change in paper-pixels-robust's learner: photometric
augmentation only, no widening schedule, the lr falling to a tenth over 450 iterations."""
PRESETS["paper-pixels-robust-cpu"] = {
    "doc": "paper-pixels-robust on the CPU: 128 envs, the dataset and minibatches scaled to them, the plain scene and "
    "photometric augmentation of half of each minibatch only (under the training appearance the student lost every "
    "stack within the CPU run, and the widened geometric augmentation cost more plain stacks than it bought; with "
    "every image augmented the first fits lost most stacks), the lr falling to a tenth over 450 iterations; "
    "--max-minutes 80 from paper-pixels.pt made the shipped paper-pixels-robust.pt (benchmarks/RESULTS.md)",
    "env": {**PRESETS["paper-pixels-robust"]["env"], "num_envs": 128, "device": "cpu", "appearance": "none"},
    "ppo": {
        **PRESETS["paper-pixels-robust"]["ppo"],
        **_PHOTOMETRIC_DECAYING,
        "teacher_buffer": 32768,
        "num_minibatches": 4,
    },
    "iterations": 600,
}
PRESETS["paper-pixels-camera"] = {
    "doc": "paper-pixels-robust under the renderer's camera geometry alone (issue #31): DAgger from "
    "paper-pixels-robust.pt (pass --init-policy), half of the episodes drawn with a quarter of the training zooms and "
    "mount offsets (appearance train_camera at strength 0.25: <= 1 %, <= 1 mm, <= 0.25 deg), the other half plain, "
    "so that the student stops reading the gripper's state off the exact pixels of the finger it sees; no geometric "
    "augmentation and no widening schedule (the renderer moves the camera), photometric augmentation of half of "
    "each minibatch, the lr falling to a tenth over 450 iterations; 2048 GPU envs (on 2 CPU cores: "
    "paper-pixels-camera-cpu; --env appearance_strength=1 for the full training offsets); the shipped "
    "paper-pixels-camera.pt is paper-pixels-camera-cpu's soup, then --env appearance_strength=1 --max-minutes 6, "
    "then the same from that run's policy.pt with --iterations 3000 --max-minutes 7.4, on one H200 "
    "(benchmarks/RESULTS.md)",
    "env": {
        **PRESETS["paper-pixels-robust"]["env"],
        "appearance": "train_camera",
        "appearance_strength": 0.25,
        "appearance_share": 0.5,
    },
    "ppo": {
        **PRESETS["paper-pixels-robust"]["ppo"],
        **_PHOTOMETRIC_DECAYING,
    },
    "iterations": 600,
}
PRESETS["paper-pixels-camera-cpu"] = {
    "doc": "paper-pixels-camera on the CPU: 128 envs, the dataset and minibatches scaled to them (at the full "
    "training offsets the CPU run lost a third of its grasps); the CPU's camera fine-tune (shipped until the GPU "
    "one, from it, replaced it) is two steps: --init-policy monopick/pretrained/paper-pixels-robust.pt "
    "--iterations 250 --out runs/geoC, then three seeds of --init-policy runs/geoC/policy.pt --env "
    "appearance_strength=0.5 --env seed=S --ppo-seed P --iterations 345 (S, P = 0, 0; 7, 1; 11, 2), averaged by "
    "monopick soup (benchmarks/RESULTS.md)",
    "env": {**PRESETS["paper-pixels-camera"]["env"], "num_envs": 128, "device": "cpu"},
    "ppo": dict(PRESETS["paper-pixels-robust-cpu"]["ppo"]),
    "iterations": 600,
}
