"""Device drivers, one package per device family, reached by name through ``puppet.registry``."""

# puppet's guard decides, before any driver module loads, whether the compiled
# extensions (some of them here) or their sources are imported.
import puppet  # noqa: F401
