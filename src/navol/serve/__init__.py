"""HTTP policy server (NavDP-compatible and native) and client."""
