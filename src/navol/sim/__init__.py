"""Camera, ray-cast renderer, diff-drive robot, batched MPC tracker and the batched NavEnv."""
