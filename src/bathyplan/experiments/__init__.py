"""Experiments: campaigns of many independent survey runs."""
