"""MonoNav first-party planners plugins (registered through entry points in pyproject.toml)."""
