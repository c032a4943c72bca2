"""Outputs: what leaves the daemon (servo safety envelope, network streams)."""
