"""Gain sets that ship with vrs-symbolic (package data ``vrs_symbolic.gains``; see ``vrs_symbolic.catalog``).

This folder stays at the top of the checkout; ``setup.py`` maps it into the package, so a wheel
installed anywhere loads ``paper`` and the tuned sets by name.
"""
