"""The robots: one sans-I/O state machine per robot (``Agent``), holding its
own spanning tree and its replicated view of the auction, turning incoming
messages into outgoing ones.  No sockets, clocks or randomness in here."""
