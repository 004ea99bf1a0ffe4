"""The NavDP-style diffusion policy with critic: parts, presets, sampling, checkpoints."""
