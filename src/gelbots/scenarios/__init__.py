"""Scenario builders: worlds, protocols and run drivers for the report's set-ups (one module
per scenario), e.g. :mod:`gelbots.scenarios.gelbot`, the three-block walking gel bot between two
plates (report §II.B, Figs. 6-8; docs/model.md §8)."""
