"""Offline pretraining and the online imitation (NavOL) loop."""
