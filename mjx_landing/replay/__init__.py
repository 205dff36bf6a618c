"""Looking at what a robot did: one rollout of a sweep re-simulated, plotted, filmed."""
