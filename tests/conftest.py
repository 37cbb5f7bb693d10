import jax
import gripdesign as gd

jax.config.update("jax_enable_x64", True)


