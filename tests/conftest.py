# The library never switches float64 on; the tests do, before anything traces.
import jax

jax.config.update("jax_enable_x64", True)

# Compiled code on disk, as the CLI does (the library leaves JAX's configuration alone).
from jaxdelay.cli._common import enable_compile_cache

enable_compile_cache()
