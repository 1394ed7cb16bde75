"""Deep RL on the tuning task: the Gymnasium environment and Stable-Baselines3 training (the rl extra)."""
