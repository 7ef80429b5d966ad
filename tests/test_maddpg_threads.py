"""``learner_threads``: MADDPG's gradient passes on two threads learn the one-thread parameters, bit for bit."""

from __future__ import annotations

from typing import Any

import pytest
import torch as th
from test_maddpg_fused_step import check_same_learning
from test_team_reference_run import digest

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.actor_terms import ActiveAgentMask
from sb3_marl.maddpg.threads import GRAIN_SIZE, MIN_PARALLEL_ROWS, IntraOpThreads, serial_product, serial_reduction
from sb3_marl.saving import load, save_model
from sb3_marl.teams import TeamModelSpec, TeamTrainer

#: the zoo config's shapes (batch 1024, 2 x 64, 3 defenders in 5v3), whose products and tensors are large enough to be
#: split over threads; a small buffer and few steps keep the tests short
ZOO_SHAPES = {"learning_starts": 64, "batch_size": 1024, "train_freq": 4, "device": "cpu"}


@pytest.fixture(autouse=True)
def one_thread() -> Any:
    before = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(before)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("DefenseAttack-5v3-v0", {}),
        ("DefenseAttack-5v3-v0", {"local_critic": True}),
        ("DefenseAttack-5v3-v0", {"policy_kwargs": {"net_arch": {"pi": [64, 64], "qf": [256, 8]}}}),
        ("DefenseAttackTeams-2v2-v0", {"actor_terms": [ActiveAgentMask()]}),
    ],
    ids=["centralized", "local", "narrow_last_layer", "active_mask"],
)
def test_two_threads_learn_what_autograd_learns_on_one(env_id: str, kwargs: dict[str, Any]) -> None:
    """Autograd's step on one thread against the fused step with ``learner_threads=2``: the same parameters, targets
    and Adam moments after several steps (the products of 1, 5 and 8 rows run on one thread)."""
    model = MADDPG("MlpPolicy", make_vec_env(env_id, n_envs=2, seed=0), seed=0, learner_threads=2, **{**ZOO_SHAPES, **kwargs})
    model.learn(256)
    assert th.get_num_threads() == 1  # the passes' setting is undone
    check_same_learning(model)


def test_team_critic_with_opponents_on_two_threads() -> None:
    hyperparams = {key: value for key, value in ZOO_SHAPES.items() if key != "device"}
    spec = TeamModelSpec(MADDPG, {**hyperparams, "buffer_size": 10_000, "learner_threads": 2}, "maddpg")
    trainer = TeamTrainer(
        make_vec_env("DefenseAttackTeams-2v2-v0", n_envs=2, seed=0), {"attacker": spec, "defender": spec}, seed=0
    )
    try:
        trainer.learn(2 * 4 * 40)
        attacker = trainer.models["attacker"]
        assert isinstance(attacker, MADDPG) and attacker.n_opponents == 2 and attacker.learner_threads == 2
        check_same_learning(attacker)
    finally:
        trainer.close()


def test_seeded_run_with_two_threads_is_the_one_thread_run() -> None:
    def run(threads: int) -> str:
        env = make_vec_env("DefenseAttack-5v3-v0", n_envs=2, seed=3)
        model = MADDPG("MlpPolicy", env, seed=3, learner_threads=threads, **{**ZOO_SHAPES, "train_freq": 1})  # type: ignore[arg-type]
        model.learn(64 + 6 * 20)
        assert model._n_updates >= 20
        return digest(model.policy)

    assert run(2) == run(1)


def test_operations_of_the_passes_keep_their_bits_on_two_threads() -> None:
    """What the rules rest on, at the zoo config's shapes: products of 12 or more output rows, reductions over one
    dimension and elementwise operations give the same bits on two threads; products of 5 rows may not, hence the
    rule (if this build gives them the same bits too, the rule only costs a little speed)."""
    gen = th.Generator().manual_seed(0)

    def rand(*shape: int) -> th.Tensor:
        return th.randn(*shape, generator=gen)

    rows, hidden = 3072, 64
    x, h, g, w, b = rand(rows, 38), rand(rows, hidden).relu(), rand(rows, hidden), rand(hidden, hidden), rand(hidden)
    ops = {
        "forward": lambda: th.addmm(b, h, w.T),
        "input gradient": lambda: th.mm(g, w),
        "weight gradient": lambda: th.mm(g.T, x),
        "joint first layer": lambda: th.mm(rand(1024, 129).T, rand(1024, hidden)),
        "bias gradient": lambda: th.sum(g, 0),
        "agents' sum": lambda: th.sum(g.view(1024, 3, hidden), 1),
        "relu backward": lambda: th.ops.aten.threshold_backward(g, h, 0),
        "softmax": lambda: th.softmax(rand(1024, 3, 5), -1),
    }
    for name, op in ops.items():
        state = gen.get_state()
        one = op()
        gen.set_state(state)
        with IntraOpThreads(2):
            two = op()
        assert th.equal(one, two), name
    with IntraOpThreads(2):
        assert th.get_num_threads() == 2
        with serial_product(5):
            assert th.get_num_threads() == 1
        with serial_product(MIN_PARALLEL_ROWS), serial_reduction(GRAIN_SIZE):
            assert th.get_num_threads() == 2
        with serial_reduction(GRAIN_SIZE + 1):
            assert th.get_num_threads() == 1
    assert th.get_num_threads() == 1


def test_learner_threads_is_checked_and_not_saved(tmp_path: Any) -> None:
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    with pytest.raises(ValueError, match="learner_threads"):
        MADDPG("MlpPolicy", env, learner_threads=0)
    model = MADDPG("MlpPolicy", env, seed=0, learner_threads=2, learning_starts=64, batch_size=32, device="cpu")
    model.learn(128)
    save_model(model, tmp_path / "model.zip", env)
    loaded = load(tmp_path / "model.zip", env=env, device="cpu")
    assert isinstance(loaded, MADDPG) and loaded.learner_threads == 1  # the machine's choice, not the model's
