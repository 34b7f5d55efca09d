# The library never switches float64 on; the tests do, before anything traces.
import jax

jax.config.update("jax_enable_x64", True)
