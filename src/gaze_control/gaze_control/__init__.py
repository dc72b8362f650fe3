"""Estimators, hybrid adaptive controller, bring-up and experiments for the gaze head."""
