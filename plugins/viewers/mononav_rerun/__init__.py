"""mononav-rerun: a MonoNav hook plugin that shows a flight in the Rerun viewer.

Switched on per run with ``MONONAV_VIEWER=rerun[:MODE[:ADDRESS]]`` (see :mod:`.settings`);
``mononav view RUN_OR_DATASET`` builds a recording after the fact. Importing this package
imports neither rerun nor numpy-heavy code: ``mononav`` loads every hook plugin at start.
"""

__version__ = "0.1.0"
