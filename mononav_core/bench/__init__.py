"""``mononav bench``: navigation benchmark suites (worlds x seeds x variants) on Ray.

``suite`` reads suite files into episodes, ``execute`` flies them (Ray tasks or in process) into
episodes.jsonl, ``report`` turns that file alone into tables with confidence intervals and plots.
"""
