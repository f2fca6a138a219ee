"""The Tello / Robomaster TT bridge: telemetry parsing, stick mapping, the djitellopy link, the node,
and a Tello emulator that speaks the SDK text protocol over UDP."""
