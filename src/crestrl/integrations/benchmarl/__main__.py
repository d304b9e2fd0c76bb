"""BenchMARL's command line with crestrl's tasks: ``python -m crestrl.integrations.benchmarl
algorithm=mappo task=crestrl/leaders_coa [key=value ...]``, any override of BenchMARL's
``benchmarl/run.py``. It registers the tasks and puts their YAML files on Hydra's search path,
then hands over to BenchMARL's own entry point."""

from __future__ import annotations

import sys

from crestrl.integrations.benchmarl import CONFIG_DIR, register


def main() -> None:
    """Run one BenchMARL experiment (or a Hydra ``-m`` sweep) from the command line."""
    register()
    from benchmarl.run import hydra_experiment

    sys.argv.append(f"hydra.searchpath=[file://{CONFIG_DIR}]")
    hydra_experiment()


if __name__ == "__main__":
    main()
