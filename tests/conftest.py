import os

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

# The CLI's defaults (one CPU device per core, a persistent compilation cache in the home directory) would depend
# on which test starts the JAX backend first; the tests run on one device, without a cache, unless they ask.
os.environ.setdefault("RAILJAX_CACHE_DIR", "off")
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1").strip()
