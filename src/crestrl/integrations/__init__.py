"""crestrl's environments inside third-party frameworks, each an optional extra.

* :mod:`crestrl.integrations.benchmarl` -- the multi-cell scenarios as BenchMARL tasks
  (``pip install -c constraints.txt -e '.[benchmarl]'``, in a virtualenv of its own).

Integrations sit above the envs: they import :mod:`crestrl.envs` and the config, and nothing
in crestrl imports them. Importing one never imports its framework; that happens on first use.
"""
