"""The LCM hardware interface (RD-9): the station's message types (lcmtypes/, generated), their
checks (messages), and the LeafSystems that turn messages into the station's contract ports and
back (interface: the controller's side; driver: the arm driver's side, as the hardware
simulator and a real driver must behave). docs/hardware.md documents the wire format."""
