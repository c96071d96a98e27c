"""The agents' wire protocol: typed messages, their msgpack encoding and the
Zenoh key expressions they travel on."""
