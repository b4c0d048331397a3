"""Analyses as functions returning data: the paper reproduction and the cross-validation."""
