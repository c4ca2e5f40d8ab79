"""DAgger: the dataset holds exactly what the teacher answered, control passes from teacher to student on schedule,
the regression fits, and a run resumes exactly."""

import copy

import pytest
import torch

from monopick.rl.config import ConfigError, DaggerConfig, TrainConfig
from monopick.rl.dagger import DaggerRunner
from monopick.rl.learner import Learner
from monopick.train import train
from monopick.training.checkpoints import load_checkpoint

STATE_DIM, ACTIONS = 5, 7


class CountingEnv:
    """Env contract with identifiable data: obs["state"][i] = (step, env index, noise...); it records the actions."""

    def __init__(self, num_envs: int, seed: int) -> None:
        self.num_envs, self.device, self.state_dim, self.action_dim = num_envs, torch.device("cpu"), STATE_DIM, ACTIONS
        self.generator = torch.Generator().manual_seed(seed)
        self.steps, self.received, self.emitted = 0, [], []

    def _obs(self) -> dict[str, torch.Tensor]:
        state = torch.randn(self.num_envs, STATE_DIM, generator=self.generator)
        state[:, 0] = self.steps
        state[:, 1] = torch.arange(self.num_envs)
        self.emitted.append(state.clone())
        return {"state": state}

    def reset(self) -> dict[str, torch.Tensor]:
        return self._obs()

    def step(self, actions: torch.Tensor):
        self.received.append(actions.clone())
        self.steps += 1
        zeros = torch.zeros(self.num_envs)
        done = torch.zeros(self.num_envs, dtype=torch.bool)
        return self._obs(), zeros, done, done, {}


def linear_teacher(weights: torch.Tensor):
    return lambda obs: torch.tanh(obs["state"] @ weights)


def make_runner(rng, num_envs=4, horizon=3, buffer=24, teacher_iterations=2, **overrides):
    cfg = TrainConfig.from_flat(dict(
        obs_mode="state", teacher="expert", horizon=horizon, teacher_buffer=buffer, num_minibatches=1,
        teacher_iterations=teacher_iterations, seed=int(rng.integers(1000)), **overrides,
    ))  # fmt: skip
    env = CountingEnv(num_envs, seed=int(rng.integers(1000)))
    weights = torch.randn(STATE_DIM, ACTIONS, generator=torch.Generator().manual_seed(int(rng.integers(1000))))
    weights[:2] = 0.0  # the answer depends on the noise columns, not on the counters that grow without bound
    learner = Learner(cfg, action_dim=ACTIONS, state_dim=STATE_DIM)
    return DaggerRunner(env, learner, linear_teacher(weights)), env, weights


def test_the_dataset_holds_each_observation_with_the_teachers_answer_and_wraps(rng):
    runner, env, weights = make_runner(rng, num_envs=4, horizon=3, buffer=24)
    runner.buffer["state"].fill_(float("nan"))  # poison: every slot read must have been written
    runner.labels.fill_(float("nan"))
    for _ in range(3):  # 3 iterations x 12 pairs into 24 slots: the first iteration is overwritten
        runner.train_iteration()
    assert runner.stored == 36
    state, labels = runner.buffer["state"], runner.labels
    assert torch.isfinite(state).all() and torch.isfinite(labels).all()
    steps, envs = state[:, 0].long(), state[:, 1].long()
    assert sorted(zip(steps.tolist(), envs.tolist(), strict=True)) == [(t, i) for t in range(3, 9) for i in range(4)]
    torch.testing.assert_close(labels, torch.tanh(state @ weights))


def test_control_passes_from_teacher_to_student_on_schedule(rng):
    runner, env, weights = make_runner(rng, teacher_iterations=2, buffer=48)
    shares = []
    for _ in range(3):
        shares.append(runner.teacher_share)
        runner.train_iteration()
    student = copy.deepcopy(runner.learner.model)  # the actor that drives the 4th iteration
    shares.append(runner.teacher_share)
    runner.train_iteration()
    assert shares == [1.0, 0.5, 0.0, 0.0]
    observed = runner.buffer["state"].view(4, 3, 4, STATE_DIM)  # iteration, step, env
    for t in range(3):  # share 1: every executed action is the teacher's; share 0: every one is the student's
        torch.testing.assert_close(env.received[t], torch.tanh(observed[0, t] @ weights))
        with torch.no_grad():
            own = student.actor_mean(student.normalize_obs({"state": observed[3, t]})).clamp(-1, 1)
        torch.testing.assert_close(env.received[9 + t], own)
        assert not torch.allclose(own, torch.tanh(observed[3, t] @ weights), atol=1e-3)


def test_a_warmup_only_collects_with_the_teacher_then_the_schedule_starts(rng):
    warmup = int(rng.integers(1, 4))
    runner, env, weights = make_runner(rng, teacher_iterations=1, buffer=12 * (warmup + 2), teacher_warmup=warmup)
    before = copy.deepcopy(runner.learner.model.state_dict())
    for _ in range(warmup):
        assert runner.teacher_share == 1.0
        metrics = runner.train_iteration()
        assert metrics["teacher_share"] == 1.0 and metrics["actor_loss"] != metrics["actor_loss"]  # NaN: no fit
    for name, value in runner.learner.model.state_dict().items():
        torch.testing.assert_close(value, before[name], msg=name)  # not one weight moved
    assert runner.learner.updates == 0 and runner.stored == 12 * warmup
    for t in range(3 * warmup):  # every env was driven by the teacher
        torch.testing.assert_close(env.received[t], torch.tanh(env.emitted[t] @ weights))
    first = runner.train_iteration()  # the first regression, on the warm-up's pairs and its own
    assert first["teacher_share"] == 1.0 and first["actor_loss"] > 0 and runner.learner.updates == 1
    assert runner.teacher_share == 0.0  # teacher_iterations=1: the student drives from here on
    with pytest.raises(ConfigError, match="teacher_warmup"):
        DaggerConfig(teacher_warmup=-1)


def test_the_teacher_floor_keeps_its_envs_with_the_teacher_after_the_handover(rng):
    runner, env, weights = make_runner(rng, num_envs=4, teacher_iterations=1, buffer=48, teacher_floor=0.5)
    for _ in range(3):
        runner.train_iteration()
    observed = runner.buffer["state"].view(4, 3, 4, STATE_DIM)[:3]  # iteration, step, env (slot 3 unwritten)
    for iteration in (1, 2):  # share 0: envs 0 and 1 still get the teacher's action, envs 2 and 3 the student's
        for t in range(3):
            executed = env.received[3 * iteration + t]
            teacher = torch.tanh(observed[iteration, t] @ weights)
            torch.testing.assert_close(executed[:2], teacher[:2])
            assert not torch.allclose(executed[2:], teacher[2:], atol=1e-3)
    assert runner.stats.episode_length.shape == (2,)  # success rates count the student's episodes alone
    with pytest.raises(ConfigError, match="teacher_floor"):
        DaggerConfig(teacher_floor=1.0)
    with pytest.raises(ConfigError, match="leave none"):
        make_runner(rng, num_envs=4, teacher_floor=0.9)


def test_held_out_envs_never_enter_the_dataset_and_score_the_student(rng):
    eps = float(rng.choice([1e-4, 10 ** rng.uniform(-3, -1)]))  # the default, or another floor of the weights
    runner, env, weights = make_runner(rng, num_envs=8, teacher_iterations=1, buffer=72, teacher_holdout=0.25,
                                       teacher_variance_eps=eps)  # fmt: skip
    metrics = [runner.train_iteration() for _ in range(3)]
    assert runner.stored == 3 * 3 * 6
    assert set(runner.buffer["state"][:, 1].long().tolist()) == set(range(6))  # envs 6 and 7 are held out
    assert runner.stats.episode_length.shape == (2,)  # success rates count the held-out envs alone
    label_variance = runner.labels[: runner.stored].double().var(0)  # the last update's weights
    executed = torch.stack(env.received[6:9]).double()[:, 6:]  # last iteration, share 0: the student drives
    answers = torch.tanh(torch.stack(env.emitted[6:9])[:, 6:] @ weights).double()
    expected = ((executed - answers).square() / (label_variance + eps)).mean()
    assert metrics[-1]["val_loss"] == pytest.approx(float(expected), rel=1e-5)
    assert metrics[-1]["val_loss"] > 0
    without = make_runner(rng, num_envs=8, teacher_iterations=1, buffer=72)[0].train_iteration()
    assert without["val_loss"] != without["val_loss"]  # NaN without a holdout
    with pytest.raises(ConfigError, match="leave none"):
        make_runner(rng, num_envs=4, teacher_floor=0.5, teacher_holdout=0.5)
    with pytest.raises(ConfigError, match="teacher_variance_eps"):
        DaggerConfig(teacher_variance_eps=0.0)


def test_the_student_fits_a_teacher_it_can_represent(rng):
    runner, env, weights = make_runner(rng, num_envs=32, horizon=8, buffer=2048, mini_epochs=20, lr=3e-3)
    losses = [runner.train_iteration()["actor_loss"] for _ in range(15)]
    assert losses[-1] < 0.1 * losses[0], losses


def test_the_lr_falls_linearly_over_teacher_lr_decay_iterations_then_stays(rng):
    lr, final, decay = float(rng.uniform(1e-4, 1e-2)), float(rng.uniform(0.05, 0.5)), int(rng.integers(2, 5))
    runner, _, _ = make_runner(rng, lr=lr, teacher_lr_decay=decay, teacher_lr_final=final)
    used = []
    for _ in range(decay + 2):
        used.append(runner.train_iteration()["lr"])
        assert float(runner.learner.optimizer.param_groups[0]["lr"]) == pytest.approx(used[-1], rel=1e-6)
    expected = [lr * (1.0 - (1.0 - final) * min(k / decay, 1.0)) for k in range(decay + 2)]
    assert used == pytest.approx(expected, rel=1e-6)
    constant, _, _ = make_runner(rng, lr=lr)
    assert [constant.train_iteration()["lr"] for _ in range(2)] == [lr, lr]
    for bad in ({"teacher_lr_decay": -1}, {"teacher_lr_final": 0.0}, {"teacher_lr_final": 1.5}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            make_runner(rng, **bad)


def test_a_buffer_smaller_than_one_iteration_is_refused(rng):
    with pytest.raises(ConfigError, match="teacher_buffer"):
        make_runner(rng, num_envs=4, horizon=3, buffer=11)


def test_a_dagger_run_resumes_exactly(tmp_path):
    argv = ["--preset", "paper-state", "--device", "cpu", "--num-envs", "4", "--quiet", "--ppo-horizon", "4",
            "--ppo-teacher-buffer", "64", "--ppo-teacher-iterations", "2", "--ppo-mini-epochs", "2"]  # fmt: skip
    straight = train([*argv, "--iterations", "4", "--out", str(tmp_path / "a")])
    train([*argv, "--iterations", "2", "--out", str(tmp_path / "b")])
    resumed = train([*argv, "--iterations", "4", "--out", str(tmp_path / "b"), "--resume"])
    a, b = load_checkpoint(straight / "checkpoint.pt"), load_checkpoint(resumed / "checkpoint.pt")
    assert all(torch.equal(a["learner"]["model"][k], b["learner"]["model"][k]) for k in a["learner"]["model"])
    assert torch.equal(a["dagger"]["labels"], b["dagger"]["labels"])
    assert a["dagger"]["stored"] == b["dagger"]["stored"] == 64


class StackingEnv(CountingEnv):
    """Every episode lasts one step and stacks when ``self.stacks`` says; an appearance whose strength it records."""

    appearance = "drawn per world"  # the runner only asks whether the env has one

    def __init__(self, num_envs: int, seed: int) -> None:
        super().__init__(num_envs, seed)
        self.stacks, self.strengths = True, []

    def set_appearance_strength(self, strength: float) -> None:
        self.strengths.append(strength)

    def step(self, actions: torch.Tensor):
        obs, reward, done, _, _ = super().step(actions)
        flag = torch.full((self.num_envs,), self.stacks)
        info = {"grasped": flag, "lifted_aligned": flag, "stacked": flag}
        return obs, reward, torch.ones_like(done), done, info


def test_the_widening_schedule_follows_the_students_stack_rate_and_resumes(rng):
    step = float(rng.choice([0.1, 0.25]))
    cfg = TrainConfig.from_flat(dict(
        obs_mode="state", teacher="expert", horizon=3, teacher_buffer=96, num_minibatches=1, teacher_iterations=1,
        teacher_warmup=1, teacher_holdout=0.25, teacher_widen_at=0.8, teacher_widen_step=step,
        seed=int(rng.integers(1000)),
    ))  # fmt: skip
    env = StackingEnv(8, seed=int(rng.integers(1000)))
    teacher = linear_teacher(torch.as_tensor(rng.normal(size=(STATE_DIM, ACTIONS)), dtype=torch.float32))
    runner = DaggerRunner(env, Learner(cfg, action_dim=ACTIONS, state_dim=STATE_DIM), teacher)
    assert runner.widening == 0.0 and env.strengths == [0.0]  # the appearance starts plain
    widths = [runner.train_iteration()["widening"] for _ in range(4)]  # warm-up (teacher drives: no widening)
    assert widths == pytest.approx([0.0, 0.0, step, 2 * step])
    assert env.strengths[-1] == pytest.approx(3 * step)
    saved = copy.deepcopy(runner.state_dict())
    env.stacks = False  # the student stops stacking: the recent rate falls below 0.8 at once, and it narrows
    falling = [runner.train_iteration()["widening"] for _ in range(6)]
    assert falling == pytest.approx([max(3 - i, 0) * step for i in range(6)])
    again = DaggerRunner(env, Learner(cfg, action_dim=ACTIONS, state_dim=STATE_DIM), teacher)
    again.load_state_dict(saved)
    assert again.widening == pytest.approx(3 * step) and env.strengths[-1] == pytest.approx(3 * step)
    assert torch.equal(again._recent, saved["recent_episodes"])
    full = DaggerRunner(StackingEnv(8, 0), Learner(TrainConfig.from_flat(dict(
        obs_mode="state", teacher="expert", horizon=3, teacher_buffer=96, num_minibatches=1)),
        action_dim=ACTIONS, state_dim=STATE_DIM), teacher)  # fmt: skip
    assert full.widening == 1.0 and full.env.strengths == []  # no schedule: full ranges, the env's own
    with pytest.raises(ConfigError, match="teacher_widen_at"):
        TrainConfig.from_flat(dict(obs_mode="state", teacher_widen_at=0.5))
    with pytest.raises(ConfigError, match="teacher_widen_step"):
        DaggerConfig(teacher_widen_step=0.0)
