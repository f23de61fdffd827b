"""The live link: the twin following its running cell over OPC UA and MQTT (docs/live.md).

:mod:`~twin.live.mapping` reads ``cells/<name>/live.toml``; :mod:`~twin.live.shadow` keeps the
line's state from the plant's events; :mod:`~twin.live.predict` forecasts the next 30 minutes;
:mod:`~twin.live.drift` detects changes of the cycle times; :mod:`~twin.live.plantlog` writes the
session as a plant log; :mod:`~twin.live.writeback` holds the SF write-back's rules;
:mod:`~twin.live.opcua` and :mod:`~twin.live.mqtt` are the links; :mod:`~twin.live.plant` is the
virtual plant; :mod:`~twin.live.session` runs them.
"""
