"""mononav-rerun: see a MonoNav flight in the Rerun viewer.

``viewer: {type: rerun, mode: save|spawn|serve|connect}`` in a config (or ``mononav run CONFIG
--viewer rerun[:MODE]``) records the run as ``flight.rrd`` (:mod:`.viewer`);
``mononav view RUN_OR_DATASET`` builds a recording after the fact (:mod:`.offline`).
Importing this package imports neither rerun nor anything heavy.
"""

__version__ = "0.1.0"
