"""Pure STC geometry: grid maps, the STC graph of mega cells, estimated costs,
spanning trees, circumnavigation paths, metrics and the plan checker.

Nothing in this package does I/O beyond reading map files, and nothing here
knows about agents, messages or transports."""
