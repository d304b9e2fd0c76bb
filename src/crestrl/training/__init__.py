"""The training loop: DDPG agents on the batched environment, checkpoints, logs, resume.

:mod:`crestrl.training.trainer` holds :class:`~crestrl.training.trainer.Trainer` and
:func:`~crestrl.training.trainer.train_run`; it imports torch, so this package file does not.
"""
