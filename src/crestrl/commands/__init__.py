"""The bodies of the CLI commands, one function per command, called by :mod:`crestrl.cli`.

- :mod:`crestrl.commands.runs`: ``simulate``, ``render``, ``train`` and ``evaluate``;
- :mod:`crestrl.commands.demo`: ``make demo``'s job.
"""
