"""crestrl: collective neural crest cell migration with particle dynamics and deep RL."""

__version__ = "0.1.0"

# Before anything imports numba: 512-bit vectors on AVX-512 hosts (CRESTRL_WIDE_VECTORS=0 opts
# out) and a threading layer that survives fork() (NUMBA_THREADING_LAYER wins); see
# crestrl._numba_setup.
from crestrl import _numba_setup

_numba_setup.configure()
_numba_setup.configure_threading()

# Registers "crestrl/SingleLeader-v0" with Gymnasium; the env modules themselves load lazily.
from crestrl import envs as envs  # noqa: E402 (after the numba set-up above)
