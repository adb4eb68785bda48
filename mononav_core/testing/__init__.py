"""Contract test suites (one per plugin kind) and small test doubles.

A plugin's tests subclass the suite of its kind and provide a fixture that builds the
component; see docs/plugins.md.
"""
