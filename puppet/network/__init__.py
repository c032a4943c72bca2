"""Several daemons, one performance: stations publish over Zenoh, a stage subscribes.

* :mod:`puppet.network.section` – the ``[network]`` config section.
* :mod:`puppet.network.session` – a Zenoh session opened from it, with safe defaults.
* :mod:`puppet.network.keys` – the key expressions (``puppet/<stage>/<station>/<kind>``).
* :mod:`puppet.network.codec` – the binary per-tick batch of channel samples.
* :mod:`puppet.network.clock` – the stage ↔ station clock offset and round trip.

Nothing here imports ``zenoh`` at module level: a config naming no network
checks and runs without it installed.
"""
