"""What crosses the wire: the message schemas (:mod:`~service.protocol.messages`), zenoh sessions, keys and
liveliness tokens (:mod:`~service.protocol.transport`, :mod:`~service.protocol.zenoh_file`) and the Python
client of the service (:mod:`~service.protocol.client`). It imports nothing else of ``service``.
"""
