"""Formations that ship with vrs-symbolic: slots (l_i, theta_i) as TOML (package data; see ``vrs_symbolic.formation``)."""
