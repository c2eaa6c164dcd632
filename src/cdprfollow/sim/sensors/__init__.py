"""Sensor models: distance sensors and the external camera."""
