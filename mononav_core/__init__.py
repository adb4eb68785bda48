"""MonoNav core: interfaces, data types, frames, cameras, config, plugin discovery and the loop.

Nothing here imports a plugin package by name; plugins are found through entry points.
"""

__version__ = "0.1.0"
