"""Sampling strategies beyond the uniform chunks: adaptive refinement, sequential sampling."""
