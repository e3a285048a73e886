"""The survey loop on a simulated clock, its evaluation, outputs and figures."""
