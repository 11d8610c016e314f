"""Transports: MAVLink vehicle links and the mock vehicle, Zenoh messaging.

``links`` never imports ``planner``: the onboard service composes the two.
"""
