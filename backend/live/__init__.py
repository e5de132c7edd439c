"""Live data for consoles: the bus (in-process or Redis) and the viewers' WebSocket."""
