"""The smallest real trainings: a couple of PPO iterations on the real model, for tests of the training loop."""

from engine.control.policy import PPOConfig
from engine.learn.config import TrainConfig

TINY_PPO = PPOConfig(transitions_per_iteration=64, epochs=2, minibatch_size=32)


def tiny_config(**fields) -> TrainConfig:
    """Two iterations of two workers of 4 environments, a short MCN pre-training, a checkpoint every iteration;
    `fields` override."""
    defaults = dict(
        iterations=2,
        workers=2,
        envs_per_worker=4,
        mcn_pretrain_transitions=256,
        mcn_pretrain_steps=20,
        checkpoint_every=1,
    )
    return TrainConfig(**(defaults | fields))
