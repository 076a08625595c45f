"""tecvp-jax: a JAX/MJX batch simulator for tuning the gains of TeCVP (Sun et al., Sensors 2023, 23, 4051).

Importing the package sets the XLA flag that avoids a CPU deadlock (see ``_xla``) before JAX initialises.
"""

from tecvp_jax import _xla  # noqa: F401  (must run before jax is imported)

__version__ = "0.1.0"
