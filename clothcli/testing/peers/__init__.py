"""Protocol-level peers of real devices on loopback (127.0.0.x), for tests and for trying `rig check`."""
