"""The CLI commands, one module per command, called by :mod:`crestrl.cli`.

Each command module (``simulate``, ``train``, ``evaluate``, ``sweep``, ``map``, ``demo``,
``render``, ``reproduce``, ``export_pretrained``, ``bench``, ``scenarios``) owns its options
(``add_parser(sub)``), its checks and its body (``run(args)``). Shared by several:

- :mod:`crestrl.commands.runs`: run directories, simulation, training, evaluation, rendering;
- :mod:`crestrl.commands.common`: the checks before any work (the output, the pretrained set).
"""
