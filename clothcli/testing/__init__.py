"""What clothcli ships for testing a rig without its hardware; nothing in the runtime (clothcli/rig/) imports it."""
